"""The videos: MuJoCo's offscreen renderer shows the robot and the contact forces, and the
report falls back to a keyframe strip, or says why, when no video can be made.

Rendering needs ``MUJOCO_GL`` set before MuJoCo is imported, which the test process has done
already: the frames are rendered in a child process, as ``wbc compare`` renders them
(:mod:`wbc.report.video`). Skips where no EGL library is installed (Debian ``libegl1``,
``libegl-mesa0``, ``libgl1-mesa-dri``; ``.ci/run`` installs them).
"""

from __future__ import annotations

import ctypes.util
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.commands import alive, children, command, command_line, start, wait_for
from tests.comparisons import tiny_switching
from wbc.outputs import MANIFEST, read_manifest
from wbc.report.video import TILE, VIDEO_COLUMNS, frame_rows, gl_backend, write_videos

needs_gl = pytest.mark.skipif(
    gl_backend() == "egl" and ctypes.util.find_library("EGL") is None,
    reason="no EGL library for offscreen rendering (Debian libegl1 libegl-mesa0 "
    "libgl1-mesa-dri; .ci/run installs them)",
)

FRAMES = textwrap.dedent(
    """
    import sys
    import numpy as np, pandas as pd
    from wbc.report.video import SceneRenderer
    directory, out = sys.argv[1], sys.argv[2]
    log = pd.read_csv(f"{directory}/logs/tiny_switching__qp.csv")
    qpos = np.load(f"{directory}/logs/tiny_switching__qp.npz")["qpos"]
    renderer = SceneRenderer("iCubGazeboV2_5", mu=1 / 3)
    row = log.iloc[10].copy()
    robot = renderer.render(qpos[10], None, [])
    forces = renderer.render(qpos[10], row, ["left", "right"])
    for foot in ("left", "right"):
        for kind in ("true", "cmd"):
            for c in ("fx", "fy", "fz", "mx", "my", "mz"):
                row[f"{foot}_{kind}_{c}"] = 0.0
    unloaded = renderer.render(qpos[10], row, [])
    qpos_away = qpos[10].copy()
    qpos_away[:2] += 50.0  # the robot 50 m away, the camera still looking at the origin
    renderer.camera.distance = 2.3
    renderer.data.qpos[:] = qpos_away
    import mujoco
    mujoco.mj_forward(renderer.model, renderer.data)
    renderer.renderer.update_scene(renderer.data, renderer.camera)
    renderer.camera.lookat[:] = (0.0, 0.0, 0.4)
    renderer.renderer.update_scene(renderer.data, renderer.camera)
    empty = renderer.renderer.render().copy()
    np.savez(out, robot=robot, forces=forces, unloaded=unloaded, empty=empty)
    """
)


def _child_env() -> dict[str, str]:
    return {**os.environ, "MUJOCO_GL": gl_backend(), "PYOPENGL_PLATFORM": gl_backend()}


def test_frame_rows_hold_the_last_step_on_one_clock() -> None:
    times = np.array([0.0, 0.01, 0.02, 0.35])
    np.testing.assert_array_equal(frame_rows(times, 0.5, fps=10), [0, 2, 2, 2, 3, 3])
    np.testing.assert_array_equal(frame_rows(times + 0.05, 0.2, fps=10), [-1, 2, 2])


@needs_gl
def test_a_frame_shows_the_robot_and_an_arrow_where_a_force_is(
    tiny_comparison: Path, tmp_path: Path
) -> None:
    out = tmp_path / "frames.npz"
    subprocess.run(
        [sys.executable, "-c", FRAMES, str(tiny_comparison), str(out)],
        env=_child_env(),
        check=True,
        timeout=120,
    )
    frames = np.load(out)
    robot, forces, unloaded, empty = (
        frames[k].astype(int) for k in ("robot", "forces", "unloaded", "empty")
    )
    assert robot.shape == (TILE[1], TILE[0], 3)
    # the robot: many pixels differ from the empty scene, and red ones (the iCub's covers)
    robot_pixels = np.abs(robot - empty).sum(axis=2) > 30
    assert robot_pixels.mean() > 0.05
    reddish = (robot[..., 0] > robot[..., 1] + 40) & (robot[..., 0] > robot[..., 2] + 40)
    assert (reddish & robot_pixels).sum() > 500
    # the forces: green arrow pixels appear with the logged contact forces, none without
    green = lambda image: (image[..., 1] > 150) & (image[..., 0] < 120) & (image[..., 2] < 120)  # noqa: E731
    assert green(forces).sum() > 30
    assert green(unloaded).sum() < 5
    changed = np.abs(forces - unloaded).sum(axis=2) > 30
    rows, _ = np.nonzero(changed)
    assert rows.mean() > TILE[1] / 2  # at the feet, in the lower half of the frame


@needs_gl
def test_the_comparison_has_its_video(tiny_comparison: Path) -> None:
    table = pd.read_csv(tiny_comparison / "videos" / "videos.csv", keep_default_na=False)
    assert tuple(table.columns) == VIDEO_COLUMNS
    row = table.iloc[0]
    assert (row.scenario, row.kind, row.runs) == (
        "tiny_switching",
        "video",
        "qp+socp+jerk+jerk_radial",
    )
    video = tiny_comparison / row.file
    assert video.is_file() and video.read_bytes()[4:8] == b"ftyp"  # an MP4 container
    assert row.frames == len(frame_rows(np.arange(0.0, 3.4, 0.01), 3.39))
    _all_listed(tiny_comparison)  # written into the staging directory, listed with it


@pytest.fixture(scope="module")
def without_videos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``wbc compare --no-video`` of :func:`tiny_switching`, qp and jerk."""
    from wbc.cli import main

    tmp = tmp_path_factory.mktemp("no_video")
    out = tmp / "out"
    arguments = ["compare", str(tiny_switching(tmp)), "--out", str(out), "--quiet"]
    arguments += ["--no-sensitivity", "--no-video", "--backend", "qp", "--backend", "jerk"]
    assert main(arguments) == 0
    assert not (out / "videos").exists()
    return out


def _all_listed(directory: Path) -> None:
    """Every entry below ``directory`` is listed in its manifest, and none is temporary."""
    manifest = read_manifest(directory)
    assert manifest is not None
    for path in directory.rglob("*"):
        relative = path.relative_to(directory).as_posix()
        assert not path.name.endswith(".wbc-tmp"), relative
        if relative != MANIFEST:
            assert manifest.lists(relative, path.is_dir()), relative


@needs_gl
def test_the_report_renders_the_videos_in_place_through_the_manifest(
    without_videos: Path, tmp_path: Path
) -> None:
    from wbc.cli import main

    copy = tmp_path / "copy"
    shutil.copytree(without_videos, copy)
    assert main(["report", str(copy), "--video", "--quiet"]) == 0
    table = pd.read_csv(copy / "videos" / "videos.csv", keep_default_na=False)
    assert list(table["kind"]) == ["video"] and list(table["runs"]) == ["qp+jerk"]
    assert (copy / "videos" / "tiny_switching.mp4").read_bytes()[4:8] == b"ftyp"
    assert {"videos", "videos/videos.csv", "videos/tiny_switching.mp4"} <= {
        *read_manifest(copy).files,
        *read_manifest(copy).directories,
    }
    _all_listed(copy)
    html = (copy / "index.html").read_text()
    assert '<video controls muted loop preload="auto"' in html
    assert 'src="videos/tiny_switching.mp4"' in html


@needs_gl
def test_a_signal_stops_the_renderers_and_leaves_no_temporary_file(
    without_videos: Path, tmp_path: Path
) -> None:
    copy = tmp_path / "copy"
    shutil.copytree(without_videos, copy)
    page = (copy / "index.html").read_bytes()
    process = start(command("report", copy, "--video"))

    def renderers() -> list[int]:
        return [p for p in children(process.pid) if "wbc.report.video" in command_line(p)]

    wait_for(lambda: renderers() or process.poll() is not None, "the renderer")
    rendering = renderers()
    time.sleep(0.3)  # into its start (it takes seconds)
    assert process.poll() is None and rendering, process.communicate()
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=20)
    assert process.returncode == 143, stderr
    assert "Traceback" not in stderr, stderr
    assert not [pid for pid in rendering if alive(pid)]  # stopped before the command ended
    _all_listed(copy)
    assert not (copy / "videos" / "tiny_switching.mp4").exists()
    assert (copy / "index.html").read_bytes() == page


@needs_gl
def test_without_an_encoder_a_keyframe_strip_is_made(tiny_comparison: Path, tmp_path: Path) -> None:
    copy = tmp_path / "copy"
    shutil.copytree(tiny_comparison, copy)
    script = textwrap.dedent(
        """
        import sys
        from pathlib import Path
        import wbc.report.video as video
        def no_encoder(*args, **kwargs):
            raise ImportError("No module named 'imageio_ffmpeg'")
        video.encode_mp4 = no_encoder
        directory, into = Path(sys.argv[1]), Path(sys.argv[2])
        entry = video.render_scenario(directory, "tiny_switching", ["qp", "jerk"], into)
        print(entry.kind, entry.file, entry.reason, sep="|")
        """
    )
    into = tmp_path / "rendered"
    done = subprocess.run(
        [sys.executable, "-c", script, str(copy), str(into)],
        env=_child_env(),
        check=True,
        capture_output=True,
        text=True,
        timeout=120,
    )
    kind, file, reason = done.stdout.strip().splitlines()[-1].split("|")
    assert kind == "keyframes" and reason.startswith("no video could be encoded: No module")
    assert file == "videos/tiny_switching_keyframes.png"  # the name its parent gives it
    assert into.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import matplotlib.image

    strip = matplotlib.image.imread(into, format="png")
    assert strip.shape[:2] == (6 * TILE[1], 2 * TILE[0])  # six keyframes, two runs each


def test_a_renderer_that_cannot_start_is_named_in_the_report(
    tiny_comparison: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from wbc.report.compare import write_compare_report

    copy = tmp_path / "copy"
    shutil.copytree(tiny_comparison, copy)
    shutil.rmtree(copy / "videos")
    monkeypatch.setenv("MUJOCO_GL", "no-such-gl")
    table = write_videos(copy, [("tiny_switching", ["qp"])])
    row = table.iloc[0]
    assert row.kind == "none" and row.reason.startswith("the renderer failed: ")
    assert "no-such-gl" in row.reason or "MUJOCO_GL" in row.reason
    html = write_compare_report(copy).read_text()
    assert "No video of tiny_switching: the renderer failed: " in html
    assert "<video" not in html


class _CountingRenderer:
    """Stands in for SceneRenderer: a flat tile per call, counted."""

    feet = ("left", "right")

    def __init__(self) -> None:
        self.calls = 0

    def render(self, qpos, row, active):
        self.calls += 1
        return np.full((TILE[1], TILE[0], 3), self.calls % 250, dtype=np.uint8)


def test_identical_runs_are_rendered_once_per_frame_and_ended_runs_held() -> None:
    from tests.comparisons import synthetic_log
    from wbc.report.video import RunFrames, clip_frames, render_tiles

    log = synthetic_log(n=101)
    qpos = np.zeros((101, 30))
    socp_qpos = qpos.copy()
    socp_qpos[:, 3] += 1e-9  # solver tolerance: the same picture
    jerk_qpos = qpos.copy()
    jerk_qpos[:, 0] = np.linspace(0.01, 0.1, 101)  # elsewhere: a picture of its own
    runs = [
        RunFrames("qp", qpos, log, False),
        RunFrames("socp", socp_qpos, log.copy(), False),
        RunFrames("jerk", jerk_qpos[:51], log.iloc[:51], True),  # fell at 0.5 s
    ]
    renderer = _CountingRenderer()
    frames = list(render_tiles(renderer, runs))
    assert len(frames) == clip_frames(runs) == 9  # 0 to 1.0 s at 8 frames/s
    assert frames[0].shape == (TILE[1], 3 * TILE[0], 3)
    # qp once per frame, socp never, the jerk until its end (0.5 s: frames 0-4)
    assert renderer.calls == 9 + 5
    qp_tile, socp_tile = frames[3][:, : TILE[0]], frames[3][:, TILE[0] : 2 * TILE[0]]
    np.testing.assert_array_equal(qp_tile, socp_tile)
    held = [frame[:, 2 * TILE[0] :] for frame in frames[4:]]
    assert all(np.array_equal(held[0], tile) for tile in held)  # its last frame, held
    assert held[0][..., 0].mean() > held[0][..., 1].mean()  # tinted red: it failed
