"""Sweep specs: the shipped ones validate; a bad one is refused before any run, naming the
file and the key, and nothing is written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import wbc.sweep.run as sweep_run
from wbc.cli import main
from wbc.scenario import load_scenario
from wbc.sweep.plan import SweepPlan
from wbc.sweep.spec import load_spec

from .conftest import SWEEPS


@pytest.mark.parametrize("path", sorted(SWEEPS.glob("*.yaml")), ids=lambda p: p.stem)
def test_shipped_sweeps_validate(path: Path) -> None:
    plan = SweepPlan(load_spec(path))
    assert plan.variants(plan.spec.repeats.seeds)


def _tune(qp_key: str, jerk_key: str) -> dict:
    return {
        "budget": 2,
        "parameters": {
            "qp": [{"key": qp_key, "low": 20, "high": 80, "scale": [1, 1, 0.2]}],
            "jerk": [{"key": jerk_key, "low": 10, "high": 60, "scale": [1, 1, 0.3, 1, 1, 1]}],
        },
    }


PUSH = {
    "direction_deg": {"values": [0]},
    "magnitude_N": {"values": [60]},
    "delay_s": {"values": [0.02]},
    "duration": 0.1,
}


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"axis": []}, r"key 'axis': unknown key"),
        ({"name": "../evil"}, r"key 'name': must be 1-64"),
        ({"axes": [{"key": "simulation.friction"}]}, r"axes\[0\]': give exactly one of values"),
        (
            {"axes": [{"key": "simulation.friction", "range": {"start": 0.5, "stop": 1.0}}]},
            r"axes\[0\].range': give exactly one of num and step",
        ),
        (
            {"axes": [{"key": "a.b", "random": {"distribution": "beta", "low": 0, "high": 1}}]},
            r"axes\[0\].random.distribution': must be one of",
        ),
        ({"repeats": {"seeds": [1, 1]}}, r"repeats.seeds': has repeated seeds"),
        (
            {"backends": ["nope"]},
            r"key 'backends': .*push_forward_100N.yaml: no run labelled 'nope'; labels: qp, socp, "
            r"jerk$",
        ),
        (
            {"backends": ["jerk_radial"], "set": {"backends.2.label": "jerk_ke0"}},
            r"key 'backends': .*no run labelled 'jerk_radial'; labels: qp, socp, jerk_ke0; "
            r"backends: qp, socp, jerk$",
        ),
        (
            {"axes": [{"key": "simulation.frction", "values": [1.0]}]},
            r"key 'simulation.frction': unknown key",
        ),
        (
            {"axes": [{"key": "simulation.friction", "values": [1.0, -0.5]}]},
            r"axis.simulation.friction=-0.5.*key 'simulation.friction': must be > 0",
        ),
        (
            {"push": {**PUSH, "phase": {"values": ["swing"]}}},
            r"key 'push.phase.values': must be among two_feet",
        ),
        (
            {"push": {**PUSH, "phase": {"values": ["one_foot"]}}},
            r"key 'push.phase': no one foot in the scenario's state machine",
        ),
        ({"push": {**PUSH, "delay_s": {"values": [0.1]}}}, r"ends after the simulation"),
        ({"limits": {"unsafe": 100, "resolution": 1e-9}}, r"limits.resolution': needs more"),
        (
            {"axes": [{"key": "sensing.latency", "values": [0.0, 0.0005]}]},
            r"axis.sensing.latency=0.0005.*key 'sensing.latency': .*not a whole number",
        ),
        (
            {
                "tune": {
                    "budget": 2,
                    "parameters": {"qp": [{"key": "controller.rate", "low": 50, "high": 200}]},
                }
            },
            r"tune.parameters': every run of the sweep is tuned.*jerk, qp",
        ),
        (
            {
                "tune": {
                    "budget": 2,
                    "held_out": {"seeds": [2, 5]},
                    "parameters": {
                        "qp": [{"key": "controller.rate", "low": 50, "high": 200}],
                        "jerk": [{"key": "controller.rate", "low": 50, "high": 200}],
                    },
                }
            },
            r"tune.held_out': the held-out seeds must differ.*\[2\]",
        ),
        (  # push_forward_100N lists qp, socp, jerk; the sweep runs qp and jerk
            {"axes": [{"key": "backends.1.options.solver", "values": ["clarabel", "ecos"]}]},
            r"key 'axes\[0\]': backends.1.options.solver sets the run 'socp' of "
            r"push_forward_100N.yaml, which the sweep does not run \(qp is backends.0, jerk is "
            r"backends.2\)",
        ),
        (
            {"tune": _tune("backends.2.momentum_gains.kp_com", "backends.2.options.kp")},
            r"key 'tune.parameters.qp\[0\].key': backends.2.momentum_gains.kp_com sets the run "
            r"'jerk' of push_forward_100N.yaml, not 'qp'",
        ),
        (
            {"tune": _tune("backends.0.momentum_gains.kp_com", "backends.2.options.kq")},
            r"key 'tune.parameters.jerk': the gains e000 \{'backends.2.options.kq': .*\}: "
            r".*push_forward_100N.yaml: key 'backends\[2\].options': .*'kq'",
        ),
    ],
)
def test_a_bad_spec_is_refused_before_any_run(
    write_spec, tmp_path: Path, monkeypatch, capsys, changes: dict, message: str
) -> None:
    def no_cluster(*args, **kwargs):
        raise AssertionError("a cluster was started")

    monkeypatch.setattr(sweep_run, "connect", no_cluster)
    spec = write_spec(changes)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out)]) == 2
    error = capsys.readouterr().err
    assert error.startswith("wbc: error: ") and str(spec) in error
    assert re.search(message, error), error
    assert not out.exists()


def test_the_plant_keys_sweep_and_their_seeds_follow_the_repeats(write_spec) -> None:
    """docs/sweeps.md, "The plant's keys": axes over model_error and sensing, and the plant's
    seeds among the seed keys, reach every variant's scenario."""
    spec = write_spec(
        {
            "axes": [
                {"key": "model_error.mass_scale", "values": [0.95, 1.05]},
                {"key": "sensing.latency", "values": [0.0, 0.005]},
            ],
            "repeats": {
                "count": 2,
                "seed": 3,
                "seed_keys": ["model_error.links.seed", "actuation.seed", "sensing.seed"],
            },
        }
    )
    plan = SweepPlan(load_spec(spec))
    variants = plan.variants(plan.spec.repeats.seeds)
    assert len(variants) == 2 * 2 * 2
    for variant in variants:
        scenario = load_scenario(variant.base.path, variant.overrides)
        seed = variant.columns["seed"]
        assert scenario.model_error.links.seed == scenario.actuation.seed == seed
        assert scenario.sensing.seed == seed
        assert scenario.model_error.mass_scale == variant.columns["axis.model_error.mass_scale"]
        assert scenario.sensing.latency == variant.columns["axis.sensing.latency"]
    assert {v.columns["seed"] for v in variants} == {3, 4}


@pytest.mark.parametrize("options", [["-q"], ["--progress"], ["--no-progress"]])
def test_the_common_options_are_taken_and_a_bad_spec_still_refused(
    write_spec, tmp_path: Path, monkeypatch, capsys, options: list[str]
) -> None:
    def no_cluster(*args, **kwargs):
        raise AssertionError("a cluster was started")

    monkeypatch.setattr(sweep_run, "connect", no_cluster)
    spec, out = write_spec({"timeout_s": 0}), tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), *options]) == 2
    assert capsys.readouterr().err == (
        f"wbc: error: {spec}: key 'timeout_s': must be > 0.0, got 0\n"
    )
    assert not out.exists()


def test_an_axis_over_one_runs_gains_pairs_each_of_its_values_once(write_spec) -> None:
    # push_forward_100N's jerk is backends.2: its K_p changes the jerk's runs alone
    kp = [[15, 15, 5, 15, 15, 15], [30, 30, 10, 30, 30, 30]]
    plan = SweepPlan(
        load_spec(write_spec({"axes": [{"key": "backends.2.options.kp", "values": kp}]}))
    )
    tasks = plan.run_tasks(plan.variants(plan.spec.repeats.seeds))
    qp = [t for t in tasks if t.label == "qp"]
    jerk = [t for t in tasks if t.label == "jerk"]
    assert len(qp) == len(jerk) == 4  # 2 values x 2 seeds
    assert len({t.run_id for t in qp}) == 2  # one qp run per seed, computed once
    assert len({t.run_id for t in jerk}) == 4
    # every jerk run has a variant of its own, paired with exactly one qp row of its seed
    assert len({t.variant_id for t in jerk}) == 4
    assert sorted(t.variant_id for t in qp) == sorted(t.variant_id for t in jerk)
    for task in jerk:
        (partner,) = [t for t in qp if t.variant_id == task.variant_id]
        assert dict(partner.columns) == dict(task.columns)
