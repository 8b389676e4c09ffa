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
    stacked = _kernels.stack_contacts({}, (), 2, 3, 5, 6, 3)
    assert [a.shape for a in stacked] == [(0, 3), (0,), (6, 0), (6, 0)]
    with pytest.raises(TypeError, match="cannot be interpreted as an integer"):
        _kernels.stack_contacts({}, (), 2, 3, 5, 6, 3.5)
    with pytest.raises(KeyError, match="'left'"):
        _kernels.stack_contacts({}, ("left",), 2, 3, 5, 6, 3)
    with pytest.raises(ValueError, match="foot_states must map names to FootState"):
        _kernels.stack_contacts({"left": (1, 2)}, ("left",), 2, 3, 5, 6, 3)
    with pytest.raises(ValueError, match="feet must be a tuple of foot names"):
        _kernels.stack_contacts({}, ["left"], 2, 3, 5, 6, 3)


def test_no_argument_tuple_is_needed_for_keywords() -> None:
    with pytest.raises(TypeError):
        _kernels.k_violation(wrenches=np.zeros(6), constants=np.zeros(7))


def test_stack_wrenches_is_concatenate_of_the_active_feet() -> None:
    rng = np.random.default_rng(0)
    wide = rng.standard_normal((6, 3))
    measured = {
        "left": wide[:, 1],  # strided view
        "right": list(rng.standard_normal(6)),
        "third": rng.standard_normal(6).astype(np.float32),
    }
    for feet in [("left",), ("right", "left"), ("left", "right", "third"), ()]:
        expected = np.concatenate([np.asarray(measured[f], float) for f in feet] or [np.zeros(0)])
        stacked = _kernels.stack_wrenches(measured, feet)
        np.testing.assert_array_equal(stacked, expected)
        assert stacked.flags.c_contiguous and stacked.dtype == np.float64
    with pytest.raises(KeyError, match="'fourth'"):
        _kernels.stack_wrenches(measured, ("left", "fourth"))
    with pytest.raises(ValueError, match=r"measured wrench of foot 'left' must .* shape \(6,\)"):
        _kernels.stack_wrenches({"left": np.zeros(7)}, ("left",))
    with pytest.raises(ValueError, match="feet must be a tuple of foot names"):
        _kernels.stack_wrenches(measured, ["left"])


def test_split_wrenches_gives_new_arrays_per_foot_in_order() -> None:
    stacked = np.arange(12.0)
    parts = _kernels.split_wrenches(stacked, ("right", "left"))
    assert list(parts) == ["right", "left"]
    np.testing.assert_array_equal(parts["right"], stacked[:6])
    np.testing.assert_array_equal(parts["left"], stacked[6:])
    parts["right"][:] = -1.0  # a copy: the stacked array is not touched
    np.testing.assert_array_equal(stacked, np.arange(12.0))
    with pytest.raises(ValueError, match="wrenches has 12 elements, expected 6"):
        _kernels.split_wrenches(stacked, ("left",))


def test_all_finite_is_numpys_isfinite_all() -> None:
    big = np.finfo(float).max
    cases = [
        np.zeros(0),
        np.arange(12.0),
        np.array([big, big, -big]),  # a plain sum would overflow to inf
        np.array([1.0, np.inf]),
        np.array([-np.inf, 2.0]),
        np.array([np.nan, 1.0]),
        np.arange(12.0).reshape(3, 4)[:, 1],  # strided
        [1.0, 2.0],
    ]
    for values in cases:
        assert _kernels.all_finite(values) is bool(np.isfinite(values).all()), values
