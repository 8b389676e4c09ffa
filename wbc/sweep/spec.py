"""Sweep specs: one YAML file per sweep, validated before anything runs.

A spec names the base scenario file(s) and backends, fixed ``--set`` overrides, axes over any
scenario key, derived push axes, seeded repeats, and optionally the push limits to bisect and
a tuning protocol. See ``sweeps/*.yaml`` and ``docs/sweeps.md`` for every key. A typo, an
unknown key, a wrong type or an out-of-range value raises :class:`SweepSpecError` naming the
file, the key and what is allowed, as a scenario file does.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any, NamedTuple

from wbc.scenario import ScenarioError, Section

__all__ = [
    "PHASES",
    "AxisSpec",
    "LimitSpec",
    "ParameterSpec",
    "PushSpec",
    "RandomDraw",
    "RepeatSpec",
    "SweepSpec",
    "SweepSpecError",
    "TuneSpec",
    "load_spec",
]

#: What a push's start time is measured from (see :mod:`wbc.sweep.axes`).
PHASES = ("two_feet", "one_foot", "lift_off", "touch_down")

NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
"""A sweep name: letters, digits, ``_ . -``, 1-64 characters, not starting with ``.`` or ``-``."""

DISTRIBUTIONS = ("uniform", "loguniform", "normal", "integers")


class SweepSpecError(ScenarioError):
    """A sweep spec is invalid; the message names the file and the key."""


class _SpecSection(Section):
    """A :class:`wbc.scenario.Section` whose errors are :class:`SweepSpecError`."""

    def error(self, key: str, message: str) -> SweepSpecError:
        path = ".".join(p for p in (self.where, key) if p) or "<top level>"
        return SweepSpecError(f"{self.source}: key '{path}': {message}")

    def section(self, key: str) -> _SpecSection:
        return _SpecSection(
            self.value(key, {}), f"{self.where}.{key}" if self.where else key, self.source
        )

    def child(self, raw: Any, key: str) -> _SpecSection:
        return _SpecSection(raw, f"{self.where}.{key}" if self.where else key, self.source)


class RandomDraw(NamedTuple):
    """A value drawn anew for every repeat seed (:func:`wbc.sweep.seeds.draw`).

    Attributes:
        distribution: ``uniform`` and ``loguniform`` in ``[a, b)``, ``normal`` with mean ``a``
            and standard deviation ``b``, ``integers`` in ``[a, b]``.
        a: Low end or mean.
        b: High end or standard deviation.
    """

    distribution: str
    a: float
    b: float


class AxisSpec(NamedTuple):
    """One axis of the sweep.

    Attributes:
        keys: The scenario keys it sets (``--set`` paths); several keys are set together
            (zipped), one value each.
        values: The grid values, one tuple of ``len(keys)`` values per point; empty for a
            random axis.
        random: The draw of a random axis (one key), else None.
        where: The spec key it came from, for messages (``axes[2]``, ``push.magnitude_N``).
    """

    keys: tuple[str, ...]
    values: tuple[tuple[Any, ...], ...]
    random: RandomDraw | None
    where: str


class PushSpec(NamedTuple):
    """A horizontal push added to every run, as a disturbance of the scenario.

    Attributes:
        link: Body pushed (at its centre of mass).
        duration: Length of the push, s.
        profile: ``half_sine`` or ``step``.
        direction: Axis of horizontal directions, deg (0: +x, forward; 90: +y, left).
        magnitude: Axis of peak forces, N.
        phase: Axis of what the start is measured from (:data:`PHASES`).
        delay: Axis of the start after that event, s (negative: before it).
        phase_backend: Run label whose nominal run times the phases (None: the first).
    """

    link: str
    duration: float
    profile: str
    direction: AxisSpec
    magnitude: AxisSpec
    phase: AxisSpec
    delay: AxisSpec
    phase_backend: str | None


class RepeatSpec(NamedTuple):
    """Seeded repeats: every variant runs once per seed, every backend with the same seed.

    Attributes:
        seeds: The seeds, >= 0.
        seed_keys: Scenario keys set to the seed (the force/torque noise's by default).
    """

    seeds: tuple[int, ...]
    seed_keys: tuple[str, ...]


class LimitSpec(NamedTuple):
    """The largest survived push per direction, bisected (:func:`wbc.sim.limits.bisect`).

    Attributes:
        safe: A magnitude where runs are expected to survive, N.
        unsafe: One where they are expected to fail, N.
        resolution: Width of the answer, N.
        seeds: How many of the repeat seeds (the first ones) get a bisection.
    """

    safe: float
    unsafe: float
    resolution: float
    seeds: int


class ParameterSpec(NamedTuple):
    """One tuned gain.

    Attributes:
        key: Scenario key it sets (``backends.0.momentum_gains.kp_com``).
        low: Lowest value of the parameter.
        high: Highest value.
        log: Whether the design spreads it on a log scale.
        scale: The key is set to ``value * scale`` (a vector gain from one parameter), or to
            the value itself when None.
    """

    key: str
    low: float
    high: float
    log: bool
    scale: tuple[float, ...] | None


class TuneSpec(NamedTuple):
    """The fair tuning protocol (:mod:`wbc.sweep.tune`).

    Attributes:
        budget: Gain evaluations per backend (each one runs every training variant).
        design: ``sobol`` (scrambled Sobol points) or ``grid`` (``budget`` must then be the
            grid's size for every backend).
        seed: Seed of the design.
        parameters: Per run label, its tuned gains.
        held_out: Seeds of the held-out variants (disjoint from the training seeds).
        momentum_scale: Momentum error that counts as much as ``continuity_scale``, kg m/s.
        continuity_scale: Force rate that counts as much as ``momentum_scale``, N/s.
    """

    budget: int
    design: str
    seed: int
    parameters: dict[str, tuple[ParameterSpec, ...]]
    held_out: tuple[int, ...]
    momentum_scale: float
    continuity_scale: float


class SweepSpec(NamedTuple):
    """A validated sweep spec.

    Attributes:
        name: Sweep name (:data:`NAME_PATTERN`; the file stem unless given).
        description: Free text.
        source: The spec file.
        text: The spec file's text (copied into the output directory).
        scenarios: Base scenario files, resolved against the spec's folder.
        backends: Run labels (that run alone) or backend names (every run of that backend);
            None: every run of the scenarios.
        fixed: Overrides applied to every run first, in order.
        axes: Grid and random axes; the runs are every combination of the grid axes.
        push: The derived push axes, or None.
        repeats: Seeds.
        limits: Push limits to bisect per direction, or None.
        tune: The tuning protocol, or None (a plain sweep).
        timeout_s: Wall time after which a run is stopped and recorded as a timeout, s.
        logs: Whether the per-step log of every run is kept.
    """

    name: str
    description: str
    source: Path
    text: str
    scenarios: tuple[Path, ...]
    backends: tuple[str, ...] | None
    fixed: tuple[tuple[str, Any], ...]
    axes: tuple[AxisSpec, ...]
    push: PushSpec | None
    repeats: RepeatSpec
    limits: LimitSpec | None
    tune: TuneSpec | None
    timeout_s: float
    logs: bool

    def grid_axes(self) -> tuple[AxisSpec, ...]:
        """Every axis with grid values, the push's included, in the order they vary."""
        axes = list(self.axes)
        if self.push is not None:
            p = self.push
            axes += [p.phase, p.delay, p.direction, p.magnitude]
        return tuple(a for a in axes if a.random is None)


def _key(sec: _SpecSection, where: str, key: Any) -> str:
    if not isinstance(key, str) or not key or not all(key.split(".")):
        raise sec.error(where, f"must be a dotted path such as simulation.friction, got {key!r}")
    return key


def _number(sec: _SpecSection, where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise sec.error(where, f"must be a finite number, got {value!r}")
    return float(value)


def _range(sec: _SpecSection) -> tuple[float, ...]:
    """``{start, stop, num}`` (evenly spaced, both ends) or ``{start, stop, step}``."""
    start, stop = sec.number("start"), sec.number("stop")
    has_num, has_step = "num" in sec.raw, "step" in sec.raw
    if has_num == has_step:
        raise sec.error("", "give exactly one of num and step")
    if has_num:
        num = sec.integer("num", low=1)
        if num == 1 and start != stop:
            raise sec.error("num", "must be >= 2 when start != stop")
        values = [start + (stop - start) * k / max(num - 1, 1) for k in range(num)]
        sec.known.append("step")
    else:
        step = sec.number("step", low=0.0, strict_low=True)
        count = math.floor(abs(stop - start) / step + 1e-9) + 1
        if count > 100_000:
            raise sec.error("step", f"gives {count} values; at most 100000")
        sign = 1.0 if stop >= start else -1.0
        values = [start + sign * step * k for k in range(count)]
        sec.known.append("num")
    sec.done()
    return tuple(round(v, 12) for v in values)


def _random(sec: _SpecSection) -> RandomDraw:
    distribution = sec.text("distribution", allowed=DISTRIBUTIONS)
    if distribution == "normal":
        draw = RandomDraw(distribution, sec.number("mean"), sec.number("std", low=0.0))
        sec.known += ["low", "high"]
    else:
        low, high = sec.number("low"), sec.number("high")
        if not low < high:
            raise sec.error("high", f"must be > low ({low}), got {high}")
        if distribution == "loguniform" and low <= 0:
            raise sec.error("low", f"must be > 0 for a loguniform draw, got {low}")
        if distribution == "integers" and not (low.is_integer() and high.is_integer()):
            raise sec.error("low", "integers need whole low and high")
        draw = RandomDraw(distribution, low, high)
        sec.known += ["mean", "std"]
    sec.done()
    return draw


def _axis(sec: _SpecSection, keys: tuple[str, ...], numeric: bool = False) -> AxisSpec:
    """The value source of an axis: ``values``, ``range`` or ``random`` (exactly one)."""
    given = [k for k in ("values", "range", "random") if k in sec.raw]
    if len(given) != 1:
        raise sec.error("", "give exactly one of values, range and random")
    sec.known += ["values", "range", "random"]
    if given[0] == "random":
        if len(keys) != 1:
            raise sec.error("random", "a random axis sets one key")
        return AxisSpec(keys, (), _random(sec.section("random")), sec.where)
    if given[0] == "range":
        values: list[Any] = list(_range(sec.section("range")))
    else:
        values = sec.raw["values"]
        if not isinstance(values, list) or not values:
            raise sec.error("values", f"must be a non-empty list, got {values!r}")
    points = []
    for i, value in enumerate(values):
        if len(keys) > 1:
            if not isinstance(value, list) or len(value) != len(keys):
                raise sec.error(
                    f"values.{i}", f"must be a list of {len(keys)} values (one per key)"
                )
            point = tuple(value)
        else:
            point = (value,)
        if numeric:
            point = tuple(_number(sec, f"values.{i}", v) for v in point)
        points.append(point)
    if len(set(map(repr, points))) != len(points):
        raise sec.error("values", "has repeated values")
    return AxisSpec(keys, tuple(points), None, sec.where)


def _axes(top: _SpecSection) -> tuple[AxisSpec, ...]:
    raw = top.value("axes", [])
    if not isinstance(raw, list):
        raise top.error("axes", "must be a list of {key, values | range | random}")
    axes = []
    for i, item in enumerate(raw):
        sec = top.child(item, f"axes[{i}]")
        if ("key" in sec.raw) == ("keys" in sec.raw):
            raise sec.error("", "give exactly one of key and keys")
        sec.known += ["key", "keys"]
        if "key" in sec.raw:
            keys: tuple[str, ...] = (_key(sec, "key", sec.raw["key"]),)
        else:
            raw_keys = sec.raw["keys"]
            if not isinstance(raw_keys, list) or len(raw_keys) < 2:
                raise sec.error("keys", "must be a list of at least two keys")
            keys = tuple(_key(sec, f"keys.{j}", k) for j, k in enumerate(raw_keys))
        axes.append(_axis(sec, keys))
        sec.done()
    return tuple(axes)


def _push(top: _SpecSection) -> PushSpec | None:
    if top.value("push", None) is None:
        return None
    sec = top.section("push")
    direction = _axis(sec.section("direction_deg"), ("push.direction_deg",), numeric=True)
    magnitude = _axis(sec.section("magnitude_N"), ("push.magnitude_N",), numeric=True)
    if magnitude.random is None and any(v[0] < 0 for v in magnitude.values):
        raise sec.error("magnitude_N", "magnitudes must be >= 0 (the direction gives the sign)")
    phase_sec = sec.section("phase") if "phase" in sec.raw else None
    if phase_sec is None:
        phase = AxisSpec(("push.phase",), (("two_feet",),), None, "push.phase")
        sec.known.append("phase")
    else:
        phase = _axis(phase_sec, ("push.phase",))
        if phase.random is not None:
            raise phase_sec.error("random", "the phase takes values, not a random draw")
        for (value,) in phase.values:
            if value not in PHASES:
                raise phase_sec.error("values", f"must be among {', '.join(PHASES)}; got {value!r}")
    delay = _axis(sec.section("delay_s"), ("push.delay_s",), numeric=True)
    push = PushSpec(
        link=sec.text("link", "chest"),
        duration=sec.number("duration", 0.2, low=0.0, strict_low=True),
        profile=sec.text("profile", "half_sine", allowed=("half_sine", "step")),
        direction=direction,
        magnitude=magnitude,
        phase=phase,
        delay=delay,
        phase_backend=sec.value("phase_backend", None),
    )
    if push.phase_backend is not None:
        sec.text("phase_backend")
    sec.done()
    return push


def _seeds(sec: _SpecSection, default_count: int, default_seed: int) -> tuple[int, ...]:
    """``seeds: [..]`` or ``count`` seeds from ``seed`` on."""
    if "seeds" in sec.raw:
        seeds = sec.value("seeds")
        if (
            not isinstance(seeds, list)
            or not seeds
            or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds)
        ):
            raise sec.error("seeds", f"must be a non-empty list of integers >= 0, got {seeds!r}")
        if len(set(seeds)) != len(seeds):
            raise sec.error("seeds", "has repeated seeds")
        sec.known += ["count", "seed"]
        return tuple(seeds)
    sec.known.append("seeds")
    count = sec.integer("count", default_count, low=1)
    first = sec.integer("seed", default_seed, low=0)
    return tuple(range(first, first + count))


def _repeats(top: _SpecSection) -> RepeatSpec:
    sec = top.section("repeats")
    seeds = _seeds(sec, 1, 0)
    raw_keys = sec.value("seed_keys", ["measurement.seed"])
    if not isinstance(raw_keys, list):
        raise sec.error("seed_keys", "must be a list of keys")
    keys = tuple(_key(sec, f"seed_keys.{i}", k) for i, k in enumerate(raw_keys))
    sec.done()
    return RepeatSpec(seeds, keys)


def _limits(top: _SpecSection, push: PushSpec | None, repeats: RepeatSpec) -> LimitSpec | None:
    if top.value("limits", None) is None:
        return None
    sec = top.section("limits")
    if push is None:
        raise sec.error("", "bisects the push magnitude: the spec needs a push section")
    limits = LimitSpec(
        safe=sec.number("safe", 0.0, low=0.0),
        unsafe=sec.number("unsafe", low=0.0),
        resolution=sec.number("resolution", low=0.0, strict_low=True),
        seeds=sec.integer("seeds", 1, low=1),
    )
    if limits.safe == limits.unsafe:
        raise sec.error("unsafe", "must differ from safe")
    if limits.resolution < abs(limits.unsafe - limits.safe) / 2**20:
        raise sec.error("resolution", "needs more than 20 halvings; give a coarser one")
    if limits.seeds > len(repeats.seeds):
        raise sec.error("seeds", f"at most the {len(repeats.seeds)} repeat seeds")
    sec.done()
    return limits


def _parameters(sec: _SpecSection, label: str, raw: Any) -> tuple[ParameterSpec, ...]:
    if not isinstance(raw, list) or not raw:
        raise sec.error(label, "must be a non-empty list of {key, low, high, log, scale}")
    parameters = []
    for i, item in enumerate(raw):
        p = sec.child(item, f"{label}[{i}]")
        low, high = p.number("low"), p.number("high")
        if not low < high:
            raise p.error("high", f"must be > low ({low}), got {high}")
        log = p.value("log", False)
        if not isinstance(log, bool):
            raise p.error("log", f"must be true or false, got {log!r}")
        if log and low <= 0:
            raise p.error("low", "must be > 0 on a log scale")
        scale = None
        if p.value("scale", None) is not None:
            raw_scale = p.raw["scale"]
            if not isinstance(raw_scale, list) or not raw_scale:
                raise p.error("scale", "must be a list of numbers")
            scale = tuple(_number(p, f"scale.{j}", v) for j, v in enumerate(raw_scale))
        parameters.append(ParameterSpec(_key(p, "key", p.value("key")), low, high, log, scale))
        p.done()
    return tuple(parameters)


def _tune(top: _SpecSection, repeats: RepeatSpec) -> TuneSpec | None:
    if top.value("tune", None) is None:
        return None
    sec = top.section("tune")
    design = sec.text("design", "sobol", allowed=("sobol", "grid"))
    budget = sec.integer("budget", low=1)
    params = sec.section("parameters")
    if not params.raw:
        raise params.error("", "give the tuned gains of at least one run label")
    parameters = {
        str(label): _parameters(params, str(label), raw) for label, raw in params.raw.items()
    }
    params.known += list(params.raw)
    params.done()
    held = sec.section("held_out")
    held_out = _seeds(held, 1, max(repeats.seeds) + 1)
    held.done()
    shared = sorted(set(held_out) & set(repeats.seeds))
    if shared:
        raise held.error(
            "", f"the held-out seeds must differ from the training ones; both: {shared}"
        )
    scales = sec.section("objective")
    tune = TuneSpec(
        budget=budget,
        design=design,
        seed=sec.integer("seed", 0, low=0),
        parameters=parameters,
        held_out=held_out,
        momentum_scale=scales.number("momentum_scale", 0.1, low=0.0, strict_low=True),
        continuity_scale=scales.number("continuity_scale", 1000.0, low=0.0, strict_low=True),
    )
    scales.done()
    if design == "grid":
        for label, group in parameters.items():
            side = round(budget ** (1.0 / len(group)))
            if side ** len(group) != budget:
                raise params.error(
                    label,
                    f"a grid of {len(group)} parameters needs a budget of n^{len(group)} "
                    f"evaluations, got {budget}",
                )
    sec.done()
    return tune


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec (the scenarios themselves are checked by the plan).

    Raises:
        SweepSpecError: The file is missing or not YAML, or a key is invalid.
    """
    from wbc.robot.config import read_yaml

    source = Path(path)
    raw = read_yaml(source, SweepSpecError, "sweep spec")
    top = _SpecSection(raw, "", source)
    name = top.text("name", source.stem)
    if not NAME_PATTERN.fullmatch(name):
        raise top.error(
            "name", f"must be 1-64 letters, digits, '_', '.' or '-' (not first), got {name!r}"
        )
    scenario_list = top.value("scenarios")
    if not isinstance(scenario_list, list) or not scenario_list:
        raise top.error("scenarios", "must be a non-empty list of scenario files")
    scenarios = []
    for i, item in enumerate(scenario_list):
        if not isinstance(item, str) or not item:
            raise top.error(f"scenarios.{i}", f"must be a file path, got {item!r}")
        file = (source.parent / item).resolve()
        if not file.is_file():
            raise top.error(f"scenarios.{i}", f"no such file: {file}")
        scenarios.append(file)
    if len(set(scenarios)) != len(scenarios):
        raise top.error("scenarios", "lists a file twice")
    backends = top.value("backends", None)
    if backends is not None and (
        not isinstance(backends, list)
        or not backends
        or not all(isinstance(b, str) for b in backends)
    ):
        raise top.error("backends", f"must be a non-empty list of run labels, got {backends!r}")
    fixed_raw = top.value("set", {})
    if not isinstance(fixed_raw, dict):
        raise top.error("set", "must be a mapping KEY: VALUE of --set overrides")
    fixed = tuple((_key(top, f"set.{k}", k), v) for k, v in fixed_raw.items())
    axes = _axes(top)
    push = _push(top)
    repeats = _repeats(top)
    keys = [k for axis in axes for k in axis.keys]
    keys += list(repeats.seed_keys)
    for key in keys:
        if keys.count(key) > 1:
            raise top.error("axes", f"the key {key} is set by two axes (or an axis and seed_keys)")
        if push is not None and key.split(".")[0] == "disturbances":
            raise top.error("axes", f"{key}: the push section sets the disturbances")
    spec = SweepSpec(
        name=name,
        description=top.text("description", ""),
        source=source,
        text=source.read_text(),
        scenarios=tuple(scenarios),
        backends=None if backends is None else tuple(backends),
        fixed=fixed,
        axes=axes,
        push=push,
        repeats=repeats,
        limits=_limits(top, push, repeats),
        tune=_tune(top, repeats),
        timeout_s=top.number("timeout_s", 600.0, low=0.0, strict_low=True),
        logs=bool(top.value("logs", False)),
    )
    if not isinstance(top.raw.get("logs", False), bool):
        raise top.error("logs", "must be true or false")
    if spec.tune is not None and spec.limits is not None:
        raise top.error(
            "limits", "a tuning spec does not bisect limits; give them a sweep of their own"
        )
    top.done()
    return spec
