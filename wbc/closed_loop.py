"""The momentum loop a law closes, as one linear system per axis.

With its wrenches realised exactly, each backend's law makes the momentum error of every axis
(x, y, z linear; then the three angular axes about the CoM) a small linear system driven by
the external wrench ``w`` the contacts do not carry (a push):

* the momentum task (QP, SOCP), state ``(I, H~)``: ``I_dot = H~``,
  ``H~_dot = -K_d H~ - K_p I + w`` (for the linear axes ``I = m (c - c_d)``: the CoM PD);
* the jerk law of eq. 21, state ``(I, H~, y)`` with ``y`` the momentum rate the measured
  contact wrenches give: ``I_dot = H~``, ``H~_dot = y + w``,
  ``y_dot = -(K_d + 1) y - (K_d + K_o^-1 + K_p) H~ - K_p I`` (with this package's
  ``K_zeta``: ``-(K_d + K_zeta) y - (K_zeta K_d + K_o^-1 + K_p) H~ - K_zeta K_p I``).

``docs/jerk.md`` ("The closed loop of the law") derives them and compares them with MuJoCo.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.linalg

__all__ = ["LinearLoop"]

#: Index of the momentum error ``H~`` in every loop's state (where ``w`` enters).
ERROR = 1


class LinearLoop(NamedTuple):
    """``x_dot = A_i x + e_1 w_i`` for each axis ``i``; ``x[0]`` is the momentum-error integral
    ``I`` (kg m, or kg m^2 for the angular axes; ``m`` times the CoM error for the linear ones),
    ``x[1]`` the momentum error ``H~`` (kg m/s, kg m^2/s).

    Attributes:
        state_matrix: ``A_i``, shape (6, d, d): x, y, z, then the three angular axes.
    """

    state_matrix: np.ndarray

    @property
    def poles(self) -> np.ndarray:
        """Eigenvalues of each ``A_i``, 1/s, shape (6, d), each row sorted by real part (most
        negative first), then by imaginary part."""
        return np.sort_complex(np.linalg.eigvals(self.state_matrix))

    @property
    def slowest_rate(self) -> np.ndarray:
        """Largest real part of each axis' poles, 1/s, shape (6,): no disturbance of that axis
        decays faster than ``exp(slowest_rate t)``."""
        return np.linalg.eigvals(self.state_matrix).real.max(axis=1)

    def response(self, wrenches: np.ndarray, step: float) -> np.ndarray:
        """States from rest under an external wrench held constant over each step.

        Exact for a piecewise-constant wrench (the simulator applies a push per physics step):
        ``x_{k+1} = exp(A h) x_k + (int_0^h exp(A s) ds) e_1 w_k``.

        Args:
            wrenches: ``w`` at the start of each step, shape (n, 6): force (N) and moment about
                the CoM (N m), world axes.
            step: Step ``h``, s, > 0.

        Returns:
            The states at the start of each step, shape (n, 6, d); the first is zero.

        Raises:
            ValueError: ``wrenches`` is not (n, 6) or ``step`` is not positive.
        """
        wrenches = np.asarray(wrenches, dtype=float)
        if wrenches.ndim != 2 or wrenches.shape[1] != 6:
            raise ValueError(f"wrenches must have shape (n, 6), got {wrenches.shape}")
        if not step > 0.0:
            raise ValueError(f"step must be > 0, got {step!r}")
        axes, d, _ = self.state_matrix.shape
        transition, gain = np.empty((axes, d, d)), np.empty((axes, d))
        for i, matrix in enumerate(self.state_matrix):
            augmented = np.zeros((d + 1, d + 1))
            augmented[:d, :d] = matrix
            augmented[ERROR, d] = 1.0
            exponential = scipy.linalg.expm(augmented * step)
            transition[i], gain[i] = exponential[:d, :d], exponential[:d, d]
        states = np.zeros((len(wrenches), axes, d))
        for k in range(len(wrenches) - 1):
            states[k + 1] = (
                np.einsum("aij,aj->ai", transition, states[k]) + gain * wrenches[k][:, None]
            )
        return states
