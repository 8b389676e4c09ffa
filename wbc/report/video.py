"""Videos of a comparison's runs, rendered offscreen by MuJoCo from the recorded states.

For every scenario of a comparison directory, each run's recorded ``qpos``
(``logs/SCENARIO__LABEL.npz``) is posed in a rendering scene (the plant's scene with the
robot's visual meshes added as geoms that neither collide nor weigh,
:mod:`wbc.robot.visuals`), ``mj_forward`` places the bodies, and the contact forces of the
log are drawn on top: MuJoCo's contact force on each sole (green arrow, from its centre of
pressure), the commanded ``f*`` (orange arrow, from its own CoP) and the controllers' friction
cone ``||f_t|| <= mu f_z`` of every foot in contact (grey lines, apex at the CoP). The runs
of a scenario are tiles of one video side by side, on one clock, so they play in step; a run
that ended early (a fall) stays on its last frame, darkened and tinted red.

The video is H.264 in MP4 (``imageio-ffmpeg``'s ffmpeg). Where no video can be encoded, a
PNG strip of keyframes is written instead; where nothing can be rendered (no OpenGL), the
reason is recorded. ``videos/videos.csv`` lists, per scenario, what was made and why
(:data:`VIDEO_COLUMNS`), and the report shows it.

Rendering needs an OpenGL context without a display: MuJoCo reads ``MUJOCO_GL`` when it is
imported, so each scenario renders in a fresh ``python -m wbc.report.video`` process with
``MUJOCO_GL`` set (``egl`` unless the environment names another, e.g. ``osmesa``); a crash
of the GL library cannot take the comparison with it.

The files go through the output layer (:mod:`wbc.outputs`): a renderer writes only into a
temporary file its parent made (:func:`wbc.outputs.temporary_file`), which the parent lists
in the manifest (in-place writers: ``wbc report --video``) and renames into place when it is
complete. On an error or a signal the parent stops the renderers at once (they also die with
it, on Linux) and removes their temporary files.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from wbc.metrics import LOADED_FZ
from wbc.outputs import move_into_place, temporary_file, write_atomic
from wbc.report.verdict import ended_early

VIDEO_DIR = "videos"
"""Subdirectory of a comparison directory holding the videos and ``videos.csv``."""

VIDEO_TABLE = f"{VIDEO_DIR}/videos.csv"
"""What was rendered per scenario, relative to the comparison directory."""

FPS = 8
"""Frames per second of simulated time (videos play in real time)."""

TILE = (256, 320)
"""Width and height of one run's tile, px (multiples of 16, as H.264 wants)."""

KEYFRAMES = 6
"""Frames per run in the keyframe strip written where no video can be encoded."""

FORCE_LENGTH = 0.8
"""Length of a force arrow carrying the robot's whole weight, m."""

CONE_HEIGHT = 0.25
"""Height of the drawn friction cones, m."""

ROBOT_ALPHA = 0.55
"""Opacity of the robot's meshes, so that the force arrows inside the legs stay visible."""

VIDEO_COLUMNS = ("scenario", "kind", "file", "runs", "frames", "renderer", "seconds", "reason")
"""Columns of ``videos/videos.csv``: ``kind`` is ``video``, ``keyframes`` or ``none``."""

DEFAULT_GL = "egl"

_GREEN = (0.0, 1.0, 0.2, 1.0)
_ORANGE = (1.0, 0.55, 0.0, 1.0)
_CONE = (0.9, 0.9, 0.9, 0.6)


class VideoEntry(NamedTuple):
    """One row of ``videos/videos.csv``."""

    scenario: str
    kind: str
    file: str
    runs: str
    frames: int
    renderer: str
    seconds: float
    reason: str


def gl_backend() -> str:
    """The OpenGL platform the renderer asks MuJoCo for (``MUJOCO_GL``, else ``egl``)."""
    return os.environ.get("MUJOCO_GL", DEFAULT_GL)


def frame_rows(times: np.ndarray, end: float, fps: float = FPS) -> np.ndarray:
    """The log row shown at each frame of a clip lasting ``end`` s: the last row at or before
    the frame's time (-1 before the first row), shape (frames,)."""
    frames = np.arange(0.0, end + 1e-9, 1.0 / fps)
    return np.searchsorted(times, frames + 1e-9, side="right") - 1


class RunFrames(NamedTuple):
    """What one tile shows: a run's recorded states and its log."""

    label: str
    qpos: np.ndarray
    log: pd.DataFrame
    failed: bool


class SceneRenderer:
    """Offscreen renderer of one robot's runs (needs ``MUJOCO_GL`` set before ``mujoco`` is
    imported; see the module docstring).

    Args:
        robot: Robot config name or path.
        mu: Friction coefficient of the drawn cones (the controllers' ``contacts.mu``).
        size: Width and height of a frame, px.
    """

    def __init__(self, robot: str, mu: float, size: tuple[int, int] = TILE) -> None:
        import mujoco

        from wbc.robot import build_description, build_mujoco_scene, load_robot_config
        from wbc.robot.visuals import VISUAL_GROUP, read_visual_meshes

        self._mujoco = mujoco
        config = load_robot_config(robot)
        meshes = read_visual_meshes(config.urdf_path)
        self.scene = build_mujoco_scene(build_description(config), visual_meshes=meshes)
        self.model = model = self.scene.model
        self.data = mujoco.MjData(model)
        ground = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "ground")
        model.geom_rgba[ground] = (0.55, 0.6, 0.65, 1.0)
        model.vis.headlight.ambient[:] = 0.35
        model.vis.headlight.diffuse[:] = 0.6
        visual = model.geom_group == VISUAL_GROUP
        model.geom_rgba[visual, 3] = ROBOT_ALPHA
        self.weight = float(model.body_mass.sum() * -model.opt.gravity[2])
        self.mu = mu
        self.feet = tuple(config.feet)
        self.renderer = mujoco.Renderer(model, height=size[1], width=size[0])
        flags = self.renderer.scene.flags  # half the cost of a frame in software rendering
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance, self.camera.azimuth, self.camera.elevation = 1.9, 150.0, -18.0

    def render(self, qpos: np.ndarray, row: pd.Series | None, active: Sequence[str]) -> np.ndarray:
        """One frame, shape (height, width, 3), uint8: the robot at ``qpos`` with the forces
        of the log row ``row`` (none when None) and the cones of the ``active`` feet."""
        mujoco = self._mujoco
        self.data.qpos[:] = qpos
        mujoco.mj_forward(self.model, self.data)
        self.camera.lookat[:] = (qpos[0], qpos[1], 0.4)
        self.renderer.update_scene(self.data, self.camera)
        if row is not None:
            for foot in self.feet:
                self._draw_foot(foot, row, foot in active)
        return self.renderer.render().copy()

    def _draw_foot(self, foot: str, row: pd.Series, active: bool) -> None:
        site = self.scene.site_ids[foot]
        origin = self.data.site_xpos[site].copy()
        rotation = self.data.site_xmat[site].reshape(3, 3)
        true = np.array([row[f"{foot}_true_{c}"] for c in ("fx", "fy", "fz", "mx", "my", "mz")])
        apex = origin + rotation @ _cop(true)
        if active:
            self._cone(apex, rotation)
        self._arrow(apex, rotation @ true[:3], _GREEN, 0.03)
        commanded = np.array([row[f"{foot}_cmd_{c}"] for c in ("fx", "fy", "fz", "mx", "my", "mz")])
        if np.isfinite(commanded).all():
            self._arrow(
                origin + rotation @ _cop(commanded), rotation @ commanded[:3], _ORANGE, 0.018
            )

    def _add(self) -> Any:
        """The scene's next free geom (MuJoCo's ``MjvGeom``), None when the scene is full."""
        scene = self.renderer.scene
        if scene.ngeom >= scene.maxgeom:
            return None
        scene.ngeom += 1
        return scene.geoms[scene.ngeom - 1]

    def _connector(
        self, kind: Any, start: np.ndarray, end: np.ndarray, rgba: Sequence[float], width: float
    ) -> None:
        mujoco = self._mujoco
        geom = self._add()
        if geom is None:
            return
        mujoco.mjv_initGeom(geom, kind, np.zeros(3), np.zeros(3), np.eye(3).ravel(), np.array(rgba))
        mujoco.mjv_connector(geom, kind, width, start, end)

    def _arrow(
        self, start: np.ndarray, force: np.ndarray, rgba: Sequence[float], width: float
    ) -> None:
        length = FORCE_LENGTH * np.linalg.norm(force) / self.weight
        if length < 0.01:
            return
        end = start + force / np.linalg.norm(force) * length
        self._connector(self._mujoco.mjtGeom.mjGEOM_ARROW, start, end, rgba, width)

    def _cone(self, apex: np.ndarray, rotation: np.ndarray, sides: int = 16) -> None:
        angles = np.linspace(0.0, 2 * np.pi, sides + 1)
        radius = self.mu * CONE_HEIGHT
        rim = [
            apex + rotation @ np.array([radius * np.cos(a), radius * np.sin(a), CONE_HEIGHT])
            for a in angles
        ]
        line = self._mujoco.mjtGeom.mjGEOM_LINE
        for k in range(sides):
            self._connector(line, rim[k], rim[k + 1], _CONE, 1.5)
            if k % 2 == 0:
                self._connector(line, apex, rim[k], _CONE, 1.5)


def _cop(wrench: np.ndarray) -> np.ndarray:
    """The centre of pressure of a sole wrench in the sole frame (its origin when the foot
    carries at most :data:`wbc.metrics.LOADED_FZ`, where it has no meaningful CoP), m."""
    fz = wrench[2]
    if not fz > LOADED_FZ:
        return np.zeros(3)
    return np.array([-wrench[4] / fz, wrench[3] / fz, 0.0])


def clip_frames(runs: Sequence[RunFrames], fps: float = FPS) -> int:
    """Frames of a scenario's video: its longest run at ``fps``."""
    end = max(float(run.log["time"].iloc[-1]) for run in runs if len(run.log))
    return len(frame_rows(np.zeros(1), end, fps))


def render_tiles(
    renderer: SceneRenderer,
    runs: Sequence[RunFrames],
    fps: float = FPS,
    frames: Sequence[int] | None = None,
) -> Iterator[np.ndarray]:
    """The frames of one scenario's video: the runs' tiles side by side on one clock.

    Args:
        renderer: The scene's renderer.
        runs: The runs, left to right.
        fps: Frames per simulated second.
        frames: Only these frame indices (every frame when None).

    Yields:
        Frames, shape (height, width * len(runs), 3), uint8.
    """
    end = max(float(run.log["time"].iloc[-1]) for run in runs if len(run.log))
    rows = [frame_rows(run.log["time"].to_numpy(), end, fps) for run in runs]
    last: list[np.ndarray | None] = [None] * len(runs)
    forces = [_force_columns(run.log, renderer.feet) for run in runs]
    for k in range(len(rows[0])) if frames is None else frames:
        tiles: list[np.ndarray] = []
        for i, run in enumerate(runs):
            row = rows[i][k]
            held = last[i]
            if row == len(run.log) - 1 and held is not None:
                tile = held
            else:
                row = max(row, 0)
                same = next(  # a run before it shows the same state and forces: its tile
                    (
                        j
                        for j in range(i)
                        if rows[j][k] >= 0
                        and _same_frame(runs[j], forces[j], rows[j][k], run, forces[i], row)
                    ),
                    None,
                )
                log_row = run.log.iloc[row]
                tile = (
                    tiles[same]
                    if same is not None
                    else renderer.render(run.qpos[row], log_row, str(log_row["active"]).split("+"))
                )
                if row == len(run.log) - 1 and run.log["time"].iloc[-1] < end - 1e-9:
                    tile = _ended(tile, run.failed)  # it ended before the others: held, dark
                    last[i] = tile
            tiles.append(tile)
        yield np.concatenate(tiles, axis=1)


def _force_columns(log: pd.DataFrame, feet: Sequence[str]) -> np.ndarray:
    """The drawn wrenches of every row (true and commanded, NaN as 0), shape (rows, n)."""
    columns = [
        f"{foot}_{kind}_{c}"
        for foot in feet
        for kind in ("true", "cmd")
        for c in ("fx", "fy", "fz", "mx", "my", "mz")
    ]
    return np.nan_to_num(log[columns].to_numpy(dtype=float))


def _same_frame(
    a: RunFrames, forces_a: np.ndarray, row_a: int, b: RunFrames, forces_b: np.ndarray, row_b: int
) -> bool:
    """Whether two runs' rows draw alike: the same contact set, poses within 1 µm or µrad and
    forces within 1 mN (qp and socp where no cone binds)."""
    return (
        a.log["active"].iat[row_a] == b.log["active"].iat[row_b]
        and np.allclose(a.qpos[row_a], b.qpos[row_b], rtol=0.0, atol=1e-6)
        and np.allclose(forces_a[row_a], forces_b[row_b], rtol=0.0, atol=1e-3)
    )


def _ended(tile: np.ndarray, failed: bool) -> np.ndarray:
    dark = tile.astype(float) * 0.55
    if failed:
        dark[..., 0] = np.minimum(dark[..., 0] + 70.0, 255.0)
    return dark.astype(np.uint8)


def encode_mp4(
    frames: Iterable[np.ndarray], path: Path, size: tuple[int, int], fps: float = FPS
) -> int:
    """Encode frames (uint8 RGB, ``size`` = (width, height)) as H.264 MP4 into ``path`` (MP4
    whatever its name); returns the count.

    Raises:
        ImportError: ``imageio-ffmpeg`` is not installed.
        OSError, RuntimeError: ffmpeg failed.
    """
    import imageio_ffmpeg

    writer = imageio_ffmpeg.write_frames(
        str(path),
        size,
        fps=fps,
        codec="libx264",
        pix_fmt_in="rgb24",
        pix_fmt_out="yuv420p",
        macro_block_size=16,
        quality=None,
        output_params=[
            *("-crf", "30", "-preset", "veryfast", "-movflags", "+faststart", "-f", "mp4")
        ],
        ffmpeg_log_level="error",
    )
    writer.send(None)
    count = 0
    try:
        for frame in frames:
            writer.send(np.ascontiguousarray(frame))
            count += 1
    finally:
        writer.close()
    return count


def keyframe_strip(frames: list[np.ndarray], path: Path) -> None:
    """Write frames one below the other as a PNG into ``path`` (each frame: the runs side by
    side)."""
    import matplotlib.image

    matplotlib.image.imsave(path, np.concatenate(frames, axis=0), format="png")


def _load_runs(directory: Path, scenario: str, labels: Sequence[str]) -> list[RunFrames]:
    from wbc.compare import log_path, state_path

    runs = pd.read_csv(directory / "runs.csv")
    runs = runs[runs["scenario"] == scenario].set_index("backend")
    loaded = []
    for label in labels:
        states = state_path(directory, scenario, label)
        log = pd.read_csv(log_path(directory, scenario, label))
        if not states.is_file() or not len(log):
            continue
        outcome = str(runs.loc[label, "outcome"]) if label in runs.index else "unknown"
        qpos = np.load(states)["qpos"]
        loaded.append(RunFrames(label, qpos, log, ended_early(outcome)))
    return loaded


def render_scenario(
    directory: Path, scenario: str, labels: Sequence[str], into: Path
) -> VideoEntry:
    """Render one scenario's video (or its keyframe strip) into the file ``into``; the entry
    names the file it is to become (``videos/SCENARIO.mp4`` or
    ``videos/SCENARIO_keyframes.png``; none for kind ``none``).

    Needs ``MUJOCO_GL`` set before ``mujoco`` was imported (see :func:`write_videos`).
    """
    import yaml

    from wbc.scenario import ContactParameters

    start = time.perf_counter()
    doc = yaml.safe_load((directory / "scenarios" / f"{scenario}.yaml").read_text())
    mu = float((doc.get("contacts") or {}).get("mu", ContactParameters().mu))
    runs = _load_runs(directory, scenario, labels)
    names = "+".join(run.label for run in runs)
    if not runs:
        return VideoEntry(scenario, "none", "", "", 0, gl_backend(), 0.0, "no recorded states")
    renderer = SceneRenderer(doc.get("robot", "iCubGazeboV2_5"), mu)
    size = (TILE[0] * len(runs), TILE[1])
    try:
        name = f"{scenario}.mp4"
        count = encode_mp4(render_tiles(renderer, runs), into, size)
        kind, reason = "video", ""
    except (ImportError, OSError, RuntimeError) as exc:
        name = f"{scenario}_keyframes.png"
        picks = np.linspace(0, clip_frames(runs) - 1, KEYFRAMES).round().astype(int)
        keyframe_strip(list(render_tiles(renderer, runs, frames=picks.tolist())), into)
        count, kind, reason = len(picks), "keyframes", f"no video could be encoded: {exc}"
    seconds = time.perf_counter() - start
    return VideoEntry(
        scenario, kind, f"{VIDEO_DIR}/{name}", names, count, gl_backend(), seconds, reason
    )


def write_videos(
    directory: Path,
    scenarios: Sequence[tuple[str, Sequence[str]]],
    jobs: int = 1,
    done: Callable[[VideoEntry], None] | None = None,
    add: Callable[[Iterable[str]], None] | None = None,
) -> pd.DataFrame:
    """Render every scenario's video into ``directory/videos`` and write ``videos.csv``.

    Each scenario renders in its own ``python -m wbc.report.video`` process with
    ``MUJOCO_GL`` set (:func:`gl_backend`), one per core or ``jobs`` at once if more (the
    runs are over: their step times are not disturbed); a process that fails leaves a row of
    kind ``none`` with its error as the reason. On an error or a signal here the processes
    are stopped and their temporary files removed (module docstring).

    Args:
        directory: A comparison directory with recorded states: a staging directory, or one
            written in place (then with ``add``).
        scenarios: ``(scenario, run labels)`` in report order.
        jobs: Processes at once, at least one per core.
        done: Called with each scenario's entry as it finishes (progress).
        add: Lists files, relative to ``directory``, in its manifest before they are moved
            into place (:meth:`wbc.outputs.ResumableDirectory.add`); None in a staging
            directory, which is listed whole when it is swapped in.

    Returns:
        The ``videos.csv`` table.
    """
    directory = Path(directory)
    listed = add or (lambda relatives: None)
    listed([VIDEO_TABLE])  # and the directory, before it is made
    out = directory / VIDEO_DIR
    out.mkdir(exist_ok=True)
    # one software-rendering thread per process, one process per core
    env = {"LP_NUM_THREADS": "1", **os.environ, "MUJOCO_GL": gl_backend()}
    if env["MUJOCO_GL"] == "egl":
        env.setdefault("PYOPENGL_PLATFORM", "egl")
    workers = max(1, min(max(jobs, os.cpu_count() or 1), len(scenarios)))
    lock = threading.Lock()  # over `running`, `stopping`, the manifest and the renames
    running: set[subprocess.Popen] = set()
    stopping = False

    def one(item: tuple[str, Sequence[str]]) -> VideoEntry | None:
        scenario, labels = item
        into = temporary_file(out / f"{scenario}.mp4")
        try:
            command = [sys.executable, "-m", "wbc.report.video", str(directory), scenario]
            command += [*labels, "--into", str(into), "--parent", str(os.getpid())]
            start = time.perf_counter()
            with lock:
                if stopping:
                    return None
                process = subprocess.Popen(
                    command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
                )
                running.add(process)
            stdout, stderr = process.communicate()
            with lock:
                running.discard(process)
                if stopping:
                    return None
                entry = _entry(stdout) if process.returncode == 0 else None
                if entry is None:
                    lines = (stderr or stdout).strip().splitlines()
                    reason = lines[-1] if lines else f"exit status {process.returncode}"
                    entry = VideoEntry(
                        scenario,
                        "none",
                        "",
                        "+".join(labels),
                        0,
                        env["MUJOCO_GL"],
                        time.perf_counter() - start,
                        f"the renderer failed: {reason}",
                    )
                elif entry.file:
                    listed([entry.file])
                    move_into_place(into, directory / entry.file)
            if done is not None:
                done(entry)
            return entry
        finally:
            into.unlink(missing_ok=True)

    pool = ThreadPoolExecutor(max_workers=workers)
    try:
        entries = list(pool.map(one, scenarios))
    except BaseException:
        with lock:
            stopping = True
            stopped = list(running)
        pool.shutdown(wait=False, cancel_futures=True)
        _stop(stopped)
        pool.shutdown()  # the threads remove their temporary files
        raise
    pool.shutdown()
    table = pd.DataFrame(entries, columns=list(VIDEO_COLUMNS))
    write_atomic(directory / VIDEO_TABLE, table.to_csv(index=False))
    return table


def _entry(stdout: str) -> VideoEntry | None:
    """The entry a renderer printed last (one JSON object), None if it printed none."""
    lines = [line for line in stdout.splitlines() if line.startswith("{")]
    if not lines:
        return None
    try:
        return VideoEntry(**json.loads(lines[-1]))
    except (ValueError, TypeError):
        return None


def _stop(processes: Sequence[subprocess.Popen]) -> None:
    """Stop renderers at once: SIGTERM, then SIGKILL after a second."""
    for process in processes:
        process.terminate()
    for process in processes:
        try:
            process.wait(1.0)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def _main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m wbc.report.video",
        description="Render one scenario of a comparison directory (run by wbc compare and "
        "wbc report --video): into the file --into, its entry printed as JSON.",
    )
    parser.add_argument("directory", type=Path)
    parser.add_argument("scenario")
    parser.add_argument("labels", nargs="+")
    parser.add_argument("--into", type=Path, required=True, help="the file to render into")
    parser.add_argument("--parent", type=int, required=True, help="the parent's process id")
    args = parser.parse_args(argv)
    from wbc.compare import stop_with_parent
    from wbc.outputs import set_mujoco_log

    stop_with_parent(lambda: os.getppid() == args.parent)
    set_mujoco_log(None)  # MuJoCo's warnings to stderr, never a file outside the output
    entry = render_scenario(args.directory, args.scenario, args.labels, args.into)
    print(json.dumps(entry._asdict()), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(_main())
