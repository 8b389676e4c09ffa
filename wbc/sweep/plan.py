"""The plan of a sweep: its variants and the tasks that run them, validated before any run.

A *variant* is one base scenario with the spec's fixed overrides, one point of the grid
axes, the random axes drawn from one repeat's seed, the seed keys and the push. A *run task*
is one variant and one backend run; a *limit task* is one variant without the push
magnitude and one backend run, bisected (:func:`wbc.sweep.task.limit_in_worker`).

Every distinct combination of the scenario keys the variants set is checked against the
scenario schema (:func:`wbc.scenario.parse_scenario`, no model built; the pushes, built valid
by :mod:`wbc.sweep.axes`, aside); the checks that need the robot (feet, links, a disturbance
ending after the run, backend options: :func:`wbc.scenario.load_scenario`) run on one variant
per value of each grid axis (the others at their first value, the first seed) and on the
variant whose push ends last: random draws change numbers only, which the schema checks.
An error names the spec file, the variant and the scenario key.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any, NamedTuple

from wbc.scenario import (
    Scenario,
    ScenarioError,
    apply_overrides,
    load_scenario,
    parse_scenario,
)
from wbc.sweep.axes import PhaseTimes, grid_points, push_disturbance, push_start
from wbc.sweep.identity import code_version, content_hash, physical_content
from wbc.sweep.seeds import draw, seed_overrides
from wbc.sweep.spec import PushSpec, SweepSpec, SweepSpecError

__all__ = ["Base", "LimitTask", "RunTask", "SweepPlan", "Variant"]

Overrides = tuple[tuple[str, Any], ...]


class RunTask(NamedTuple):
    """One run, as a worker receives it.

    Attributes:
        run_id: Content hash of the run (:mod:`wbc.sweep.identity`).
        variant_id: Hash of its variant (shared by every backend of the variant and seed).
        path: Base scenario file.
        overrides: Every override, in order.
        label: Backend run label.
        timeout_s: Wall time after which the run is stopped, s.
        keep_log: Whether the per-step log comes back with the result.
        code_version: The client's code version (a worker running other code refuses).
        columns: ``(name, value)`` pairs copied into the result row (sweep, axes, seed).
    """

    run_id: str
    variant_id: str
    path: str
    overrides: Overrides
    label: str
    timeout_s: float
    keep_log: bool
    code_version: str
    columns: tuple[tuple[str, Any], ...]


class LimitTask(NamedTuple):
    """One bisection of the push magnitude in one direction, as a worker receives it.

    Attributes:
        limit_id: Content hash of the variant without the magnitude, the backend, the
            bracket and the code version.
        variant_id: Hash of the variant without the magnitude.
        path: Base scenario file.
        overrides: Every override but the push.
        disturbances: The scenario's own disturbances, the push is added to them.
        push: The push section.
        direction_deg: Direction of the push, deg.
        start: Start of the push, s.
        label: Backend run label.
        safe: Magnitude expected to survive, N.
        unsafe: Magnitude expected to fail, N.
        resolution: Width of the answer, N.
        timeout_s: Wall time allowed to each closed loop, s.
        code_version: The client's code version.
        columns: ``(name, value)`` pairs copied into the result row.
    """

    limit_id: str
    variant_id: str
    path: str
    overrides: Overrides
    disturbances: tuple[Any, ...]
    push: PushSpec
    direction_deg: float
    start: float
    label: str
    safe: float
    unsafe: float
    resolution: float
    timeout_s: float
    code_version: str
    columns: tuple[tuple[str, Any], ...]

    def run_overrides(self, magnitude: float) -> Overrides:
        """The overrides of the closed loop at one magnitude."""
        push = push_disturbance(self.push, self.direction_deg, magnitude, self.start)
        return (*self.overrides, ("disturbances", [*self.disturbances, push]))


class Base(NamedTuple):
    """A base scenario of the sweep.

    Attributes:
        path: The file.
        document: Its document with the spec's fixed overrides applied.
        scenario: It validated, with those overrides.
        labels: The run labels the sweep runs on it, in the file's order.
        entries: Index of each run label in the document's ``backends`` list.
    """

    path: Path
    document: dict[str, Any]
    scenario: Scenario
    labels: tuple[str, ...]
    entries: dict[str, int]


class Variant(NamedTuple):
    """One variant of a base scenario (every backend runs it).

    Attributes:
        base: Its base scenario.
        overrides: Fixed, axis, seed and push overrides, in this order.
        variant_id: Hash of the resolved document, every backend entry included (and of the
            push's direction and start, when the magnitude is left to a bisection).
        columns: Row columns: the axis values, the seed and repeat, the push.
        grid_index: Index of each grid axis's value (to pick the variants checked in full).
        push: ``(direction_deg, start)`` of the push, or None without a push.
    """

    base: Base
    overrides: Overrides
    variant_id: str
    columns: dict[str, Any]
    grid_index: tuple[int, ...]
    push: tuple[float, float] | None


def column_value(value: Any) -> Any:
    """An axis value as a row cell: numbers as floats, strings as is, others as JSON."""
    if isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    if isinstance(value, str):
        return value
    return json.dumps(value, sort_keys=True)


def axis_column(key: str) -> str:
    """The row column of an axis key."""
    return f"axis.{key}"


PUSH_COLUMNS = {
    "push.direction_deg": "push_direction_deg",
    "push.magnitude_N": "push_magnitude_N",
    "push.phase": "push_phase",
    "push.delay_s": "push_delay_s",
}


class SweepPlan:
    """Every variant and task of a spec.

    Args:
        spec: The validated spec.

    Raises:
        SweepSpecError: A base scenario, a backend, a tuned label or a variant is invalid.
    """

    def __init__(self, spec: SweepSpec) -> None:
        self.spec = spec
        from wbc.report.html import git_sha

        self.code_version = code_version()
        self.git_sha = git_sha()
        self.bases = tuple(self._base(path) for path in spec.scenarios)
        self.phases: dict[Path, PhaseTimes] = {b.path: self._settings_phases(b) for b in self.bases}
        if spec.tune is not None:
            labels = sorted({label for b in self.bases for label in b.labels})
            if sorted(spec.tune.parameters) != labels:
                raise SweepSpecError(
                    f"{spec.source}: key 'tune.parameters': every run of the sweep is tuned, "
                    f"with the same budget: give the gains of {', '.join(labels)} (got "
                    f"{', '.join(sorted(spec.tune.parameters))})"
                )
        self.check(self.variants(self.all_seeds()))
        self._check_gains()

    def _check_gains(self) -> None:
        """Check every tuned gain of the design against the scenario schema on the first
        variant, and the first evaluation of each run label in full (backend options).

        Raises:
            SweepSpecError: A gain is invalid; the message names the label and the gains.
        """
        from wbc.sweep.tune import design

        spec = self.spec
        if spec.tune is None:
            return
        variant = self.variants(spec.repeats.seeds[:1])[0]
        base = variant.base
        for label in spec.tune.parameters:
            for k, evaluation in enumerate(design(spec.tune, label)[1:]):
                overrides = (*variant.overrides, *evaluation.overrides)
                try:
                    document = apply_overrides(base.document, overrides, base.path)
                    parse_scenario(document, base.path)
                    if k == 0:
                        load_scenario(base.path, overrides)
                except ScenarioError as exc:
                    raise SweepSpecError(
                        f"{spec.source}: key 'tune.parameters.{label}': the gains "
                        f"{evaluation.gains_id} {evaluation.values}: {exc}"
                    ) from exc

    # -- bases and phases ------------------------------------------------------------------
    def _base(self, path: Path) -> Base:
        from wbc.robot.config import read_yaml

        spec = self.spec
        try:
            scenario = load_scenario(path, spec.fixed)
        except ScenarioError as exc:
            raise SweepSpecError(f"{spec.source}: key 'scenarios' or 'set': {exc}") from exc
        if spec.backends:
            try:
                scenario = _with_runs(scenario, spec.backends)
            except ScenarioError as exc:
                raise SweepSpecError(f"{spec.source}: key 'backends': {exc}") from exc
        raw = read_yaml(path, ScenarioError, "scenario")
        document = apply_overrides(raw, spec.fixed, path)
        if spec.push is not None:
            labels = [b.label for b in scenario.backends]
            if spec.push.phase_backend is not None and spec.push.phase_backend not in labels:
                raise SweepSpecError(
                    f"{spec.source}: key 'push.phase_backend': no run {spec.push.phase_backend!r} "
                    f"in {path.name} ({', '.join(labels)})"
                )
        entries = {run.label: i for i, run in enumerate(parse_scenario(document, path).backends)}
        base = Base(path, document, scenario, tuple(b.label for b in scenario.backends), entries)
        self._check_run_keys(base)
        return base

    def _check_run_keys(self, base: Base) -> None:
        """Refuse an axis key that sets a run the sweep does not run, and a tuned key that
        sets another run than its own (``backends.N`` counts every run of the file)."""
        spec = self.spec
        by_index = {i: label for label, i in base.entries.items()}
        where = ", ".join(f"{label} is backends.{base.entries[label]}" for label in base.labels)

        def run_of(key: str) -> str | None:
            parts = key.split(".")
            if len(parts) > 1 and parts[0] == "backends" and parts[1].isdigit():
                return by_index.get(int(parts[1]))
            return None

        keys = [(a.where, k) for a in spec.axes for k in a.keys]
        keys += [(f"repeats.seed_keys.{i}", k) for i, k in enumerate(spec.repeats.seed_keys)]
        for at, key in keys:
            label = run_of(key)
            if label is not None and label not in base.labels:
                raise SweepSpecError(
                    f"{spec.source}: key '{at}': {key} sets the run {label!r} of "
                    f"{base.path.name}, which the sweep does not run ({where})"
                )
        for label, parameters in (spec.tune.parameters if spec.tune is not None else {}).items():
            for i, parameter in enumerate(parameters):
                target = run_of(parameter.key)
                if target is not None and target != label:
                    raise SweepSpecError(
                        f"{spec.source}: key 'tune.parameters.{label}[{i}].key': "
                        f"{parameter.key} sets the run {target!r} of {base.path.name}, not "
                        f"{label!r} ({where})"
                    )

    def _settings_phases(self, base: Base) -> PhaseTimes:
        """Phase times known without a run: a balancing scenario never switches; a contact-
        switching one gets provisional times until :meth:`set_phases` (no window checks)."""
        duration = base.scenario.simulation.duration
        if base.scenario.state_machine.kind == "balancing":
            return PhaseTimes(None, None, duration, "settings")
        return PhaseTimes(0.0, 0.0, duration, "provisional")

    def needs_nominal(self, base: Base) -> bool:
        """Whether the push times of ``base`` come from a nominal run."""
        return self.spec.push is not None and self.phases[base.path].source != "settings"

    def nominal_task(self, base: Base) -> RunTask:
        """The nominal run of ``base`` (fixed overrides, the file's own duration, no push)."""
        duration = load_scenario(base.path).simulation.duration
        overrides = (*self.spec.fixed, ("simulation.duration", duration))
        push = self.spec.push
        label = (push.phase_backend if push is not None else None) or base.labels[0]
        return self._task(base, overrides, label, {"set": "nominal"}, keep_log=True)

    def set_phases(self, phases: dict[Path, PhaseTimes]) -> None:
        """Use the phase times of the nominal runs, and check every variant again."""
        self.phases.update(phases)
        self.check(self.variants(self.all_seeds()))

    # -- variants ----------------------------------------------------------------------------
    def all_seeds(self) -> tuple[int, ...]:
        """The repeat seeds, and the held-out ones of a tuning."""
        held = self.spec.tune.held_out if self.spec.tune is not None else ()
        return (*self.spec.repeats.seeds, *held)

    def variants(self, seeds: Sequence[int], with_magnitude: bool = True) -> list[Variant]:
        """Every variant for these seeds (base, then seed, then the grid in spec order).

        Args:
            seeds: Repeat seeds.
            with_magnitude: False: leave the push magnitude out (the limit tasks' variants).
        """
        spec = self.spec
        grid_axes = [
            a
            for a in spec.grid_axes()
            if with_magnitude or spec.push is None or a is not spec.push.magnitude
        ]
        random_axes = list(spec.axes)
        if spec.push is not None:
            random_axes += [
                a
                for a in (spec.push.direction, spec.push.magnitude, spec.push.delay)
                if with_magnitude or a is not spec.push.magnitude
            ]
        draws = [(a.keys[0], a.random) for a in random_axes if a.random is not None]
        sizes = [len(a.values) for a in grid_axes]
        variants = []
        for base in self.bases:
            for repeat, seed in enumerate(seeds):
                drawn = {key: draw(random, seed, key) for key, random in draws}
                for flat, point in enumerate(grid_points(tuple(grid_axes))):
                    values = {**point, **drawn}
                    variants.append(
                        self._variant(base, seed, repeat, values, _unravel(flat, sizes))
                    )
        return variants

    def _variant(
        self, base: Base, seed: int, repeat: int, values: dict[str, Any], index: tuple[int, ...]
    ) -> Variant:
        spec = self.spec
        scenario_values = {k: v for k, v in values.items() if not k.startswith("push.")}
        overrides: list[tuple[str, Any]] = [*spec.fixed, *scenario_values.items()]
        overrides += seed_overrides(spec.repeats, seed)
        columns: dict[str, Any] = {
            "scenario": base.scenario.name,
            "scenario_file": str(base.path),
            "seed": seed,
            "repeat": repeat,
        }
        columns.update({axis_column(k): column_value(v) for k, v in scenario_values.items()})
        push = None
        if spec.push is not None:
            phase, delay = values["push.phase"], values["push.delay_s"]
            direction = values["push.direction_deg"]
            start = push_start(self.phases[base.path], phase, delay, spec)
            push = (direction, start)
            columns.update(
                {PUSH_COLUMNS[k]: column_value(v) for k, v in values.items() if k in PUSH_COLUMNS}
            )
            columns["push_start_s"] = start
            if "push.magnitude_N" in values:
                own = base.document.get("disturbances") or []
                disturbance = push_disturbance(
                    spec.push, direction, values["push.magnitude_N"], start
                )
                overrides.append(("disturbances", [*own, disturbance]))
        document = apply_overrides(base.document, overrides[len(spec.fixed) :], base.path)
        unset_push = push if spec.push is not None and "push.magnitude_N" not in values else None
        variant_id = content_hash("variant", physical_content(document, True), unset_push)
        return Variant(base, tuple(overrides), variant_id, columns, index, push)

    def check(self, variants: Iterable[Variant]) -> None:
        """Validate variants (see the module docstring).

        Raises:
            SweepSpecError: One is invalid; the message names the spec, the variant's values
                and the scenario key.
        """
        variants = list(variants)
        full = [
            v
            for v in variants
            if v.columns["repeat"] == 0 and sum(i > 0 for i in v.grid_index) <= 1
        ]
        pushed = [v for v in variants if v.push is not None]
        if pushed:
            full.append(max(pushed, key=lambda v: v.columns["push_start_s"]))
        checked, checked_full = set(), set()
        for variant in variants:
            base = variant.base
            without_push = [(k, v) for k, v in variant.overrides if k != "disturbances"]
            key = json.dumps([str(base.path), without_push], sort_keys=True, default=str)
            if key in checked:
                continue
            checked.add(key)
            try:
                parse_scenario(
                    apply_overrides(base.document, variant.overrides, base.path), base.path
                )
            except ScenarioError as exc:
                raise self._variant_error(variant, exc) from exc
        for variant in full:
            if variant.variant_id in checked_full:
                continue
            checked_full.add(variant.variant_id)
            try:
                load_scenario(variant.base.path, variant.overrides)
            except ScenarioError as exc:
                raise self._variant_error(variant, exc) from exc

    def _variant_error(self, variant: Variant, exc: Exception) -> SweepSpecError:
        values = ", ".join(
            f"{k}={v}" for k, v in variant.columns.items() if k not in ("scenario_file",)
        )
        return SweepSpecError(f"{self.spec.source}: the variant {values}: {exc}")

    # -- tasks -------------------------------------------------------------------------------
    def _task(
        self,
        base: Base,
        overrides: Overrides,
        label: str,
        columns: dict[str, Any],
        keep_log: bool = False,
        variant_id: str | None = None,
    ) -> RunTask:
        document = apply_overrides(base.document, overrides[len(self.spec.fixed) :], base.path)
        entry = document["backends"][base.entries[label]]
        run_id = content_hash("run", physical_content(document), entry, self.code_version)
        if variant_id is None:
            variant_id = content_hash("variant", physical_content(document, True), None)
        return RunTask(
            run_id=run_id,
            variant_id=variant_id,
            path=str(base.path),
            overrides=tuple(overrides),
            label=label,
            timeout_s=self.spec.timeout_s,
            keep_log=keep_log or self.spec.logs,
            code_version=self.code_version,
            columns=tuple({"sweep": self.spec.name, "git_sha": self.git_sha, **columns}.items()),
        )

    def run_tasks(
        self,
        variants: Sequence[Variant],
        label_overrides: dict[str, Overrides] | None = None,
        extra: dict[str, Any] | None = None,
        labels: Sequence[str] | None = None,
    ) -> list[RunTask]:
        """One task per variant and backend run.

        Args:
            variants: The variants.
            label_overrides: Per run label, overrides set after the variant's (tuned gains).
            extra: More row columns (the tuning set and gains).
            labels: Run only these labels (default: every run of the sweep).
        """
        tasks = []
        for variant in variants:
            for label in variant.base.labels:
                if labels is not None and label not in labels:
                    continue
                own = (label_overrides or {}).get(label, ())
                tasks.append(
                    self._task(
                        variant.base,
                        (*variant.overrides, *own),
                        label,
                        {"set": "sweep", **variant.columns, **(extra or {})},
                        variant_id=variant.variant_id,
                    )
                )
        return tasks

    def limit_tasks(self) -> list[LimitTask]:
        """One bisection per variant without the magnitude, backend and limit seed."""
        spec, push, limits = self.spec, self.spec.push, self.spec.limits
        if push is None or limits is None:
            return []
        tasks = []
        for variant in self.variants(spec.repeats.seeds[: limits.seeds], with_magnitude=False):
            assert variant.push is not None  # every variant of a spec with a push has one
            direction, start = variant.push
            own = tuple(variant.base.document.get("disturbances") or [])
            document = apply_overrides(
                variant.base.document, variant.overrides[len(spec.fixed) :], variant.base.path
            )
            for label in variant.base.labels:
                entry = document["backends"][variant.base.entries[label]]
                shape = (push.link, push.duration, push.profile)
                bracket = (limits.safe, limits.unsafe, limits.resolution)
                limit_id = content_hash(
                    "limit", variant.variant_id, entry, shape, bracket, self.code_version
                )
                tasks.append(
                    LimitTask(
                        limit_id=limit_id,
                        variant_id=variant.variant_id,
                        path=str(variant.base.path),
                        overrides=variant.overrides,
                        disturbances=own,
                        push=push,
                        direction_deg=direction,
                        start=start,
                        label=label,
                        safe=limits.safe,
                        unsafe=limits.unsafe,
                        resolution=limits.resolution,
                        timeout_s=spec.timeout_s,
                        code_version=self.code_version,
                        columns=tuple(
                            {"sweep": spec.name, "git_sha": self.git_sha, **variant.columns}.items()
                        ),
                    )
                )
        return tasks


def _with_runs(scenario: Scenario, names: Sequence[str]) -> Scenario:
    """The scenario with the runs ``names`` select: a name that is a label selects that run
    alone, any other name every run of that backend (``jerk`` is not ``jerk_radial``).

    Raises:
        ScenarioError: A name selects no run (:meth:`wbc.scenario.Scenario.with_backends`'s
            message, naming the labels there are, and the backends when they differ).
    """
    labels = [run.label for run in scenario.backends]
    backends = list(dict.fromkeys(run.backend for run in scenario.backends))
    for name in names:
        if name not in labels and name not in backends:
            try:
                scenario.with_backends([name])
            except ScenarioError as exc:
                if backends == labels:
                    raise
                raise ScenarioError(f"{exc}; backends: {', '.join(backends)}") from None
    chosen = tuple(
        run
        for run in scenario.backends
        if run.label in names or (run.backend in names and run.backend not in labels)
    )
    return replace(scenario, backends=chosen)


def _unravel(flat: int, sizes: Sequence[int]) -> tuple[int, ...]:
    index = []
    for size in reversed(sizes):
        flat, i = divmod(flat, size)
        index.append(i)
    return tuple(reversed(index))
