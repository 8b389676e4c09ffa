"""A constant offset on a measured force: where the jerk law settles, and what k_e changes.

At rest the jerk law's rate ``r`` (docs/jerk.md) vanishes only with
``(K_d + 1) A delta + K_p I = 0``: the measured wrenches carry the offset ``delta``, the true
ones balance gravity. So the momentum-error integral settles at
``I = -(K_d + 1) A delta / K_p``; its linear part is ``m (c - c_d)``, a CoM offset of
``-(K_d + 1) delta_x / (K_p m)`` for an offset ``delta_x`` on a sole's measured ``f_x``.
``k_e`` (eq. 24) pulls ``xi`` towards ``xi_d`` only along the null space of ``A``: it
cannot move this offset. The QP never reads the measured wrenches.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from wbc.metrics import com_errors
from wbc.scenario import load_scenario
from wbc.sim.runner import build_controller, run_backend

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
OFFSET = 2.5  # N, on the left sole's measured f_x: the shipped ft_offset scenario


@pytest.fixture(scope="module")
def scenario(tmp_path_factory: pytest.TempPathFactory):
    doc = yaml.safe_load((SCENARIOS / "ft_offset.yaml").read_text())
    assert doc["measurement"]["offsets"]["left"] == [OFFSET, 0.0, 0.0, 0.0, 0.0, 0.0]
    doc["simulation"]["duration"] = 8.0  # settled to ~0.1 % (time constant ~1 s)
    doc["simulation"]["settle_time"] = 0.3
    path = tmp_path_factory.mktemp("ft_offset") / "ft_offset.yaml"
    path.write_text(yaml.safe_dump(doc))
    return load_scenario(path)


@pytest.fixture(scope="module")
def end_offsets(scenario) -> dict[str, np.ndarray]:
    """CoM offset c - c_d averaged over the last second, per run of the scenario (m)."""
    offsets = {}
    for run in scenario.backends:
        result = run_backend(scenario, run)
        assert result.outcome == "completed", (run.label, result.outcome)
        errors = com_errors(result.log)
        offsets[run.label] = np.array([errors[f"com_offset_end_{a}_m"] for a in "xyz"])
    return offsets


def test_jerk_settles_where_its_law_predicts(scenario, end_offsets) -> None:
    from wbc.robot import load_robot

    robot = load_robot(scenario.robot)
    for label in ("jerk_ke0", "jerk_ke1"):
        run = scenario.backend_run(label)
        gains = build_controller(scenario, run, robot).backend.gains
        predicted = -(gains.kd[0] + 1.0) * OFFSET / (gains.kp[0] * robot.model.mass)
        assert predicted == pytest.approx(-0.030, abs=1e-3)  # 3 cm behind, with these gains
        x, y, z = end_offsets[label]
        assert x == pytest.approx(predicted, rel=0.02), label
        assert abs(y) < 1e-3 and abs(z) < 1e-3, label  # an f_x offset moves the CoM in x only


def test_a_faster_zeta_shrinks_the_offset_as_the_loop_predicts(scenario) -> None:
    """``K_zeta`` (docs/jerk.md): the offset becomes ``-(K_d + K_zeta) delta / (K_zeta K_p m)``,
    the static compliance of ``JerkGains.momentum_loop`` under the force ``-delta`` the law
    believes in; 1.17 cm with ``K_zeta = 3`` against 3.01 cm with the paper's 1."""
    from wbc.robot import load_robot

    index = [run.label for run in scenario.backends].index("jerk_ke0")
    faster = load_scenario(scenario.source, [(f"backends.{index}.options.k_zeta", 3.0)])
    run = faster.backend_run("jerk_ke0")
    robot = load_robot(faster.robot)
    gains = build_controller(faster, run, robot).backend.gains
    kd, kp, kz = gains.kd[0], gains.kp[0], gains.k_zeta[0]
    predicted = -(kd + kz) * OFFSET / (kz * kp * robot.model.mass)
    wrenches = np.zeros((20001, 6))
    wrenches[:, 0] = -OFFSET
    loop_static = gains.momentum_loop().response(wrenches, 1e-3)[-1, 0, 0] / robot.model.mass
    assert loop_static == pytest.approx(predicted, rel=1e-4)
    result = run_backend(faster, run)
    assert result.outcome == "completed", result.outcome
    assert com_errors(result.log)["com_offset_end_x_m"] == pytest.approx(predicted, rel=0.02)
    assert predicted == pytest.approx(-0.0117, abs=5e-4)


def test_k_e_does_not_move_the_offset_and_the_qp_ignores_it(end_offsets) -> None:
    np.testing.assert_allclose(end_offsets["jerk_ke1"], end_offsets["jerk_ke0"], atol=1e-4)
    assert np.abs(end_offsets["qp"]).max() < 1e-6


@pytest.mark.parametrize("label", ["jerk_ke0", "jerk_ke1", "qp"])
def test_five_newtons_are_past_the_jerk_tolerance(label: str) -> None:
    """ft_offset_5N: the predicted CoM offset (6 cm) is past the heel edge of the CoP
    rectangle (4.5 cm behind the CoM): the jerk runs drift back and fall, the QP stands."""
    scenario = load_scenario(SCENARIOS / "ft_offset_5N.yaml")
    result = run_backend(scenario, scenario.backend_run(label))
    log = result.log
    drift = (log["com_x"] - log["com_ref_x"]).to_numpy()
    if label == "qp":
        assert result.outcome == "completed" and np.abs(drift).max() < 1e-4
    else:
        assert result.fell and result.outcome in ("fell", "collapsed"), result.outcome
        assert drift.min() < -0.04  # it went back before it fell
