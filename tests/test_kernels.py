"""The argument handling every compiled kernel shares (wbc._kernels)."""

from __future__ import annotations

import numpy as np
import pytest

from wbc import _kernels


def test_wrong_argument_count_names_the_kernel() -> None:
    with pytest.raises(TypeError, match=r"stationarity\(\) takes 5 arguments \(4 given\)"):
        _kernels.stationarity(np.eye(2), np.zeros(2), np.ones((1, 2)), np.zeros(2))
    with pytest.raises(TypeError, match=r"k_violation\(\) takes 2 arguments \(0 given\)"):
        _kernels.k_violation()


def test_scalar_arguments_are_checked() -> None:
    xi, xi_dot, integral, error = np.zeros(6), np.ones(6), np.zeros(6), np.ones(6)
    clipped, xi_next, integral_next, saturated = _kernels.jerk_integrate(
        xi, xi_dot, 0.5, 0.01, integral, error
    )
    assert clipped == 6 and saturated.dtype == bool and saturated.all()
    np.testing.assert_array_equal(xi_dot, 0.5)  # clipped in place
    np.testing.assert_array_equal(xi_next, 0.005)
    np.testing.assert_array_equal(integral_next, 0.01)
    with pytest.raises(TypeError, match="must be real number"):
        _kernels.jerk_integrate(xi, xi_dot, "0.5", 0.01, integral, error)
    assert _kernels.jerk_integrate(xi, xi_dot, 1, np.float32(0.01), integral, error)[0] == 0
    stacked = _kernels.stack_contacts([], 2, 3, 5, 6, 3)
    assert [a.shape for a in stacked] == [(0, 3), (0,), (6, 0), (6, 0)]
    with pytest.raises(TypeError, match="cannot be interpreted as an integer"):
        _kernels.stack_contacts([], 2, 3, 5, 6, 3.5)


def test_no_argument_tuple_is_needed_for_keywords() -> None:
    with pytest.raises(TypeError):
        _kernels.k_violation(wrenches=np.zeros(6), constants=np.zeros(7))
