"""Property: whatever names, output paths and scenario values a user gives, the loader and the
output layer either accept them or raise a :class:`wbc.exceptions.WbcError` (the command's
``wbc: error: ...``), never another exception; and nothing is written outside the output
directory: a failed command leaves every file as it was, a finished one changes the output
directory alone."""

from __future__ import annotations

import os
import tempfile
from contextlib import chdir
from pathlib import Path
from unittest import mock

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.commands import BALANCING
from wbc.cli import main
from wbc.compare import log_path
from wbc.exceptions import WbcError
from wbc.outputs import OutputDirectory
from wbc.scenario import load_scenario, parse_override, scenario_document

#: Keys a user sets, right and wrong; the values are drawn at random.
KEYS = [
    "name",
    "description",
    "robot",
    "simulation.duration",
    "simulation.timestep",
    "simulation.settle_time",
    "simulation.cone",
    "contacts.mu",
    "contacts.fz_min",
    "contacts.cop_margin",
    "controller.rate",
    "controller.posture_gains.kp",
    "state_machine",
    "state_machine.kind",
    "disturbances",
    "disturbances.0",
    "measurement.offsets",
    "measurement.offsets.left",
    "backends",
    "backends.0.label",
    "backends.0.backend",
    "backends.0.options",
    "backends.0.options.solver",
]

#: Names that have broken file paths before.
TRICKY_NAMES = ["", ".", "..", "../../victim", "a/b", "/abs", "a\0b", "x" * 300, "a__b", "é"]

scalars = (
    st.none()
    | st.booleans()
    | st.integers(min_value=-(10**30), max_value=10**30)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=12)
    | st.sampled_from(TRICKY_NAMES)
)
values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner),
    max_leaves=12,
)
keys = st.sampled_from(KEYS) | st.text(max_size=16)
#: ``--out`` paths among a sandbox's entries: a symbolic link, a dangling one, a file, an
#: earlier output, parents of the current directory.
out_parts = st.sampled_from(["..", ".", "out", "link", "dangling", "file", "earlier", "é", "x"])
out_paths = st.lists(out_parts, max_size=4).map("/".join) | st.sampled_from(["", "a\0b", "/"])


def _sandbox(root: Path) -> Path:
    """A sandbox with an earlier output, a file, a link and a dangling link; returns the
    current directory to use, three levels down (so that ``..`` stays inside)."""
    work = root / "w1" / "w2" / "w3"
    work.mkdir(parents=True)
    for folder in (root, root / "w1", root / "w1" / "w2", work):
        (folder / "file").write_text("mine")
        (folder / "link").symlink_to(root / "w1")
        (folder / "dangling").symlink_to(root / "nowhere")
    with OutputDirectory(root / "w1" / "earlier", "comparison") as earlier:
        earlier.write("runs.csv", "earlier")
    return work


def _snapshot(root: Path) -> dict[str, str]:
    out = {}
    for folder, directories, files in os.walk(root):
        for name in directories + files:
            path = Path(folder) / name
            relative = str(path.relative_to(root))
            if path.is_symlink():
                out[relative] = "-> " + os.readlink(path)
            elif path.is_dir():
                out[relative] = "/"
            else:
                out[relative] = path.read_text(errors="replace")
    return out


def _write_scenario(folder: Path, document: object) -> Path:
    path = folder / "scenario.yaml"
    path.write_text(yaml.safe_dump(document, allow_unicode=True))
    return path


@settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@given(
    changes=st.lists(st.tuples(keys, values), max_size=3),
    out=out_paths,
    commit=st.booleans(),
)
def test_no_traceback_and_nothing_written_outside_the_output(
    changes: list[tuple[str, object]], out: str, commit: bool
) -> None:
    with tempfile.TemporaryDirectory() as temporary:
        root = Path(temporary)
        work = _sandbox(root)
        document = yaml.safe_load(BALANCING.read_text())
        document["simulation"]["duration"] = 0.05
        scenario_file = _write_scenario(work, document)
        before = _snapshot(root)
        with chdir(work):
            overrides = []
            for key, value in changes:
                text = f"{key}={yaml.safe_dump(value, default_flow_style=True).strip()}"
                try:
                    overrides.append(parse_override(text.removesuffix("\n...")))
                except WbcError:
                    pass
            try:
                scenario = load_scenario(scenario_file, overrides)
            except WbcError:
                scenario = None
            # The command on the same input: it stops with 'wbc: error' (the runs replaced by
            # a failure) and leaves everything as it was.
            arguments = ["run", str(scenario_file), "--out", out, "--no-progress"]
            for key, value in overrides:
                arguments += ["--set", f"{key}={yaml.safe_dump(value, default_flow_style=True)}"]
            with mock.patch("wbc.compare._run_all", side_effect=WbcError("stopped")):
                assert main(arguments) == 2
            assert _snapshot(root) == before
            if scenario is None:
                return
            try:
                output = OutputDirectory(out, "comparison")
                with output:
                    for run in scenario.backends:
                        path = log_path(output.path, scenario.name, run.label)
                        output.write(path.relative_to(output.path), "time\n0.0\n")
                    output.write(f"scenarios/{scenario.name}.yaml", scenario_document(scenario))
                    if not commit:
                        raise WbcError("discarded")
            except WbcError:
                assert _snapshot(root) == before
                return
        after = _snapshot(root)
        changed = {path for path in set(before) | set(after) if before.get(path) != after.get(path)}
        target = output.target.relative_to(root)
        for path in map(Path, changed):  # the output, and the missing parents made for it
            assert path == target or target in path.parents or path in target.parents, path
        log = log_path(output.target, scenario.name, scenario.backends[0].label)
        assert log.is_file()
