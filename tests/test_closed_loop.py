"""wbc.closed_loop.LinearLoop: the discretised response against closed forms and an ODE
solver, and the loops of both laws against their characteristic polynomials."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from wbc.backends.jerk import JerkBackend
from wbc.closed_loop import LinearLoop
from wbc.tasks import MomentumGains


def test_a_critically_damped_loop_under_a_constant_force() -> None:
    """I(t) = F / K_p (1 - (1 + w t) exp(-w t)) for K_d = 2 w, K_p = w^2."""
    w, force, step = 7.0, 20.0, 1e-3
    gains = MomentumGains(kp_com=np.full(3, w**2), kd_com=np.full(3, 2 * w))
    wrenches = np.zeros((2001, 6))
    wrenches[:, 0] = force
    integral = gains.momentum_loop().response(wrenches, step)[:, 0, 0]
    t = step * np.arange(len(wrenches))
    exact = force / w**2 * (1.0 - (1.0 + w * t) * np.exp(-w * t))
    np.testing.assert_allclose(integral, exact, atol=1e-12 * force)


def test_the_jerk_loop_under_a_half_sine_matches_an_ode_solver() -> None:
    loop = JerkBackend(kp=30.0).gains.momentum_loop()
    step, duration = 1e-3, 0.2
    times = step * np.arange(3001)

    def force(t: float) -> float:
        return 50.0 * np.sin(np.pi * t / duration) if t < duration else 0.0

    wrenches = np.zeros((len(times), 6))
    wrenches[:, 1] = [force(t) for t in times]  # y axis only
    states = loop.response(wrenches, step)
    # held over each step, as the runner holds it
    held = lambda t, x: loop.state_matrix[1] @ x + np.array([0.0, wrenches[int(t / step), 1], 0.0])  # noqa: E731
    reference = solve_ivp(
        held, (0, times[-1]), np.zeros(3), t_eval=times, max_step=step / 4, rtol=1e-10, atol=1e-12
    )
    scale = np.abs(reference.y).max(axis=1)  # per state entry
    assert np.all(np.abs(states[:, 1, :] - reference.y.T) <= 1e-6 * scale)
    assert np.all(states[:, [0, 2, 3, 4, 5], :] == 0.0)  # the axes do not couple


def test_the_jerk_static_compliance_is_that_of_the_sensor_offset() -> None:
    """A sustained force F leaves I = (K_d + 1) F / K_p (docs/scenarios.md, the FT offset)."""
    gains = JerkBackend(kp=30.0).gains
    loop = gains.momentum_loop()
    wrenches = np.zeros((40001, 6))
    wrenches[:, 0] = 1.0
    integral = loop.response(wrenches, 1e-3)[-1, 0, 0]
    assert integral == pytest.approx((gains.kd[0] + 1.0) / gains.kp[0], rel=1e-6)


def test_the_poles_are_the_roots_of_the_characteristic_polynomials() -> None:
    jerk = JerkBackend(kp=[30, 30, 10, 5, 5, 5], ko=2.0).gains
    for axis, poles in enumerate(jerk.momentum_loop().poles):
        kp, kd, ko = jerk.kp[axis], jerk.kd[axis], jerk.ko[axis]
        expected = np.roots([1.0, kd + 1.0, kd + 1.0 / ko + kp, kp])
        np.testing.assert_allclose(poles, np.sort_complex(expected), atol=1e-9)
    np.testing.assert_allclose(
        jerk.momentum_loop().slowest_rate, jerk.momentum_loop().poles.real.max(axis=1)
    )


def test_bad_input_is_named() -> None:
    loop = MomentumGains().momentum_loop()
    with pytest.raises(ValueError, match=r"shape \(n, 6\)"):
        loop.response(np.zeros((3, 3)), 1e-3)
    with pytest.raises(ValueError, match="step must be > 0"):
        loop.response(np.zeros((3, 6)), 0.0)
    assert isinstance(loop, LinearLoop)


@pytest.mark.parametrize("k_zeta", [0.5, 1.0, 5.0])
def test_k_zeta_bounds_the_slow_pole_and_sets_the_compliance(k_zeta: float) -> None:
    """(s + K_zeta)(s^2 + K_d s + K_p) + s / K_o: a real pole in (-K_zeta, 0); a sustained
    force leaves I = (K_d + K_zeta) F / (K_zeta K_p)."""
    gains = JerkBackend(kp=30.0, k_zeta=k_zeta).gains
    loop = gains.momentum_loop()
    for axis, poles in enumerate(loop.poles):
        kp, kd, ko = gains.kp[axis], gains.kd[axis], gains.ko[axis]
        expected = np.roots(np.polyadd(np.polymul([1.0, k_zeta], [1.0, kd, kp]), [1.0 / ko, 0.0]))
        np.testing.assert_allclose(poles, np.sort_complex(expected), atol=1e-9)
        real = poles[np.abs(poles.imag) < 1e-9].real
        assert np.any((real > -k_zeta) & (real < 0.0))
    wrenches = np.zeros((60001, 6))
    wrenches[:, 0] = 1.0
    integral = loop.response(wrenches, 1e-3)[-1, 0, 0]
    expected = (gains.kd[0] + k_zeta) / (k_zeta * gains.kp[0])
    assert integral == pytest.approx(expected, rel=1e-6)
