"""Momentum-based jerk controller with contact-stable parametrised wrenches (Gazar et al.).

The backend does not choose ``f*`` by optimisation: it integrates the free parameters ``xi``
of the wrench parametrisation ``f = phi(xi)`` (:mod:`wbc.parametrization`) with the law of
eq. 21 / 24 and returns ``f* = phi(xi)``, which lies in K by construction. Per step, with the
measured wrenches ``f_m`` of the active contacts (eq. 16, 20, 21, 24, 31-33)::

    H~     = H - H_d                       H~_dot = A f_m - m g e3 - H_dot_d
    zeta   = H~_dot + K_d H~ + K_p I       I = int H~ dt (forward Euler, I(0) = 0 at reset)
    r      = H_ddot_d - (K_d + 1) H~_dot - (K_d + K_o^-1 + K_p) H~ - K_p I - A_dot f_m
    xi_dot = (A Phi)^+ r + N_{A Phi} xi_dot_0 - k_e (xi - xi_d)
    xi_dot_0 = -(Theta Phi N_{A Phi})^+ (Theta Phi (A Phi)^+ r + K_tau tau*)   (Theta_dot = 0)
    xi_d   = phi^-1(A^+ (H_dot_d + m g e3))                                  (only if k_e > 0)
    xi    <- xi + dt sat(xi_dot)           f* = phi(xi)

``(A Phi)^+`` is the Tikhonov-damped pseudo-inverse
``(A Phi)^T ((A Phi)(A Phi)^T + lambda 1)^-1`` (``= V diag(s / (s^2 + lambda)) U^T`` with the
SVD ``A Phi = U S V^T``); ``(A Phi)^+ r`` is computed as the least-squares solution of
``[A Phi; sqrt(lambda) 1] x = [r; 0]`` (QR). The null-space term uses an orthonormal basis
``Z`` of ``ker(A Phi)`` (the last ``6 nc - 6`` columns of the Q factor of ``(A Phi)^T``):
``N xi_dot_0 = Z w`` with ``w`` the minimum-norm least-squares solution of
``Theta Phi Z w = -(Theta Phi (A Phi)^+ r + K_tau tau*)`` (rank-revealing QR), which equals
the paper's ``N (Theta Phi N)^+ (...)`` for every orthonormal ``Z`` (``N = Z Z^T``). ``phi``
and ``Phi`` are evaluated together, once per step, at the integrated ``xi``. See
``docs/jerk.md`` for every choice where the paper is silent.

A whole step (the law, ``xi_d`` when ``k_e > 0``, the saturation, the integration, ``phi``
and ``Phi`` at the new ``xi``) is one call of the compiled ``wbc._kernels.jerk_step`` (the
same Householder factorisations, no LAPACK call). Its arithmetic from ``H~`` to ``xi_dot``
is also ``wbc._kernels.jerk_rate``. The rate kernel declines, and
:meth:`JerkBackend.reference_rate` (scipy's LAPACK, the formulas above written out) decides
instead, when ``lambda = 0`` and ``A Phi`` is singular or when ``Theta Phi Z`` is too
ill-conditioned (1-norm condition number above 1e10) to be certainly of full column rank:
that solve must then be the rank-revealing minimum-norm one. A declined step is computed in
parts (the separate kernels, ``reference_rate``, numpy for ``xi_d``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import ClassVar, NamedTuple

import numpy as np
from scipy.linalg import lapack

from wbc import _kernels
from wbc.backends.base import Backend, WrenchDecision, WrenchRequest
from wbc.closed_loop import LinearLoop
from wbc.contacts import RectangularContact
from wbc.linalg import minimum_norm_split, row_space_qr
from wbc.parametrization import DEFAULT_FZ_FLOOR, TANGENTIAL_MAPS, Parametrization, phi_inv
from wbc.tasks import MomentumGains

__all__ = ["JerkBackend", "JerkGains", "JerkStep"]

#: Public-code gains for the Gazebo iCub 2.5: CoM position gain [50, 50, 10] 1/s^2 on the
#: linear part of ``I`` (= m (x - x_d) up to its initial value), 5 1/s^2 on its angular part.
DEFAULT_KP: tuple[float, ...] = (50.0, 50.0, 10.0, 5.0, 5.0, 5.0)


class JerkGains(NamedTuple):
    """Gains of the jerk law (all diagonal).

    Attributes:
        kp: ``K_p``, multiplies the momentum-error integral ``I``, 1/s^2, shape (6,).
        kd: ``K_d``, multiplies the momentum error ``H~``, 1/s, shape (6,).
        ko: ``K_o``, weight of ``zeta`` in the Lyapunov function, shape (6,).
        k_tau: ``K_tau``, rate of the joint-torque decrease of Appendix II, 1/s.
        k_e: ``k_e``, regularisation of ``xi`` toward ``xi_d`` (eq. 24), 1/s.
        k_zeta: ``K_zeta``, the rate at which the law drives ``zeta`` to zero,
            ``zeta_dot = -K_zeta zeta - K_o^-1 H~``, 1/s, shape (6,). The paper's law is
            ``K_zeta = 1``; any positive value keeps Appendix II's proof
            (``V_dot = -H~' K_d H~ - zeta' K_o K_zeta zeta``). An extension of this package.
    """

    kp: np.ndarray
    kd: np.ndarray
    ko: np.ndarray
    k_tau: float
    k_e: float
    k_zeta: np.ndarray

    def lyapunov(self, integral: np.ndarray, error: np.ndarray, zeta: np.ndarray) -> float:
        """``V = I^T K_p I / 2 + |H~|^2 / 2 + zeta^T K_o zeta / 2`` of Appendix II.

        Args:
            integral: ``I``, shape (6,).
            error: ``H~``, shape (6,).
            zeta: ``zeta``, shape (6,).
        """
        return 0.5 * float(
            integral @ (self.kp * integral) + error @ error + zeta @ (self.ko * zeta)
        )

    @property
    def rate_coefficients(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(c1, c2, c3)`` of ``r = H_ddot_d - c1 H~_dot - c2 H~ - c3 I - A_dot f`` (eq. 21):
        ``K_d + K_zeta``, ``K_zeta K_d + K_o^-1 + K_p`` and ``K_zeta K_p``, shape (6,) each
        (eq. 21 itself with ``K_zeta = 1``)."""
        kz = self.k_zeta
        return self.kd + kz, kz * self.kd + 1.0 / self.ko + self.kp, kz * self.kp

    def momentum_loop(self) -> LinearLoop:
        """The law's loop when ``f = phi(xi)`` is realised exactly (eq. 21, Appendix II).

        State ``(I, H~, y)`` per axis, ``y = A f - m g e3 - H_dot_d`` the momentum rate the
        contact wrenches give: ``I_dot = H~``, ``H~_dot = y + w`` under an external wrench ``w``
        the contacts do not measure, and ``y_dot = r = -c1 y - c2 H~ - c3 I``
        (:attr:`rate_coefficients`). The characteristic polynomial
        ``(s + K_zeta)(s^2 + K_d s + K_p) + s / K_o`` is negative at ``s = -K_zeta`` and
        positive at ``s = 0``: every axis has a real pole in (-K_zeta, 0) whatever the
        positive gains, and ``w`` excites it (the zero of ``I / w``, at ``-(K_d + K_zeta)``,
        cannot cancel it). With the paper's ``K_zeta = 1`` the jerk recovers from a push with a
        time constant above 1 s (docs/jerk.md, "The closed loop of the law").
        """
        c1, c2, c3 = self.rate_coefficients
        matrix = np.zeros((6, 3, 3))
        matrix[:, 0, 1] = matrix[:, 1, 2] = 1.0
        matrix[:, 2, 0], matrix[:, 2, 1], matrix[:, 2, 2] = -c3, -c2, -c1
        return LinearLoop(matrix)


class JerkStep(NamedTuple):
    """What the jerk backend computed at its last step (for diagnostics and tests).

    Attributes:
        feet: Active contacts, stacking order of every array below.
        xi: Parameters the law was evaluated at (after switching, before integration),
            shape (6 nc,).
        xi_dot: Applied rate (after saturation), 1/s, shape (6 nc,).
        saturated: Components of ``xi_dot`` clipped at the bound, bool, shape (6 nc,).
        xi_d: Regularisation target (eq. 24), shape (6 nc,); None when ``k_e == 0``.
        integral: ``I`` used by the law, kg m and kg m^2 (momentum times s), shape (6,).
        error: ``H~ = H - H_d``, shape (6,).
        error_rate: ``H~_dot`` from the measured wrenches (eq. 16), N and N m, shape (6,).
        zeta: ``zeta = H~_dot + K_d H~ + K_p I``, shape (6,).
        started: Contacts whose ``xi`` was (re)initialised this step.
        defaulted: The subset of ``started`` initialised from the default touch-down wrench
            (measured normal force too small), not from the measured wrench.
        gains: The law's gains (for :attr:`lyapunov`).
    """

    feet: tuple[str, ...]
    xi: np.ndarray
    xi_dot: np.ndarray
    saturated: np.ndarray
    xi_d: np.ndarray | None
    integral: np.ndarray
    error: np.ndarray
    error_rate: np.ndarray
    zeta: np.ndarray
    started: tuple[str, ...]
    defaulted: tuple[str, ...]
    gains: JerkGains

    @property
    def lyapunov(self) -> float:
        """``V(I, H~, zeta)`` of Appendix II (computed when asked: the law does not use it)."""
        return self.gains.lyapunov(self.integral, self.error, self.zeta)


def _positive(name: str, value: float, allow_zero: bool = False, allow_inf: bool = False) -> float:
    """``value`` as a float, or ValueError naming the option if it is not > 0 (>= 0)."""
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    finite = math.isfinite(out) or (allow_inf and out == math.inf)
    if not finite or out < 0.0 or (out == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be {'' if allow_inf else 'finite and '}{bound}, got {out}")
    return out


_EPS = float(np.finfo(float).eps)
#: Basis of the null space of an invertible 6x6 matrix.
_NO_BASIS = np.zeros((6, 0))
_ZERO6 = np.zeros(6)
for _constant in (_NO_BASIS, _ZERO6):
    _constant.setflags(write=False)


def _damped_least_squares(
    matrix: np.ndarray, rhs: np.ndarray, root_damping: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """``x = M^T (M M^T + lambda 1)^-1 rhs`` and an orthonormal basis of ``ker(M)``.

    ``M`` (6, n), n >= 6, of full row rank; ``x`` minimises ``|M x - rhs|^2 + lambda |x|^2``.
    A wide ``M`` is first reduced with ``M^T = Q [R; 0]`` (:func:`wbc.linalg.row_space_qr`):
    ``x = Q_1 z`` where ``z`` minimises ``|R^T z - rhs|^2 + lambda |z|^2``, and ``Q_2``
    spans ``ker(M)``. The 6-variable problem is the least-squares problem
    ``[R^T; sqrt(lambda) 1] z = [rhs; 0]``, solved by QR (LAPACK ``gels``). As accurate as the
    SVD formula ``V diag(s / (s^2 + lambda)) U^T rhs``: no step squares the condition number
    of ``M`` (as ``M M^T`` would), and none is worse conditioned than ``M`` (as
    ``[M; sqrt(lambda) 1]`` would be for a wide ``M``). With ``lambda = 0``, ``x`` is the
    minimum-norm solution of ``M x = rhs``; should ``M`` then be exactly rank deficient, the
    SVD-based minimum-norm solution is returned instead.

    Args:
        matrix: ``M``, shape (6, n).
        rhs: Shape (6,).
        root_damping: ``sqrt(lambda) 1_6``, or None for ``lambda = 0``.

    Returns:
        ``x``, shape (n,), and the basis, shape (n, n - 6).
    """
    if matrix.shape[1] == 6:
        reduced, qr = matrix, None
    else:
        qr = row_space_qr(matrix)
        reduced = qr.r.T
    if root_damping is None:
        _, solution, info = lapack.dgels(reduced, rhs)
    else:
        _, solution, info = lapack.dgels(
            np.concatenate((reduced, root_damping)), np.concatenate((rhs, _ZERO6))
        )
    basis = _NO_BASIS if qr is None else qr.null_basis
    if info != 0:  # lambda = 0 and M exactly rank deficient
        return np.linalg.lstsq(matrix, rhs, rcond=None)[0], basis
    return (solution[:6] if qr is None else qr.row_basis @ solution[:6]), basis


def _least_squares(matrix: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Minimum-norm least-squares solution of ``matrix x = rhs`` (as ``numpy.linalg.lstsq``).

    QR with column pivoting (LAPACK ``gelsy``); the effective rank uses numpy's default
    cut-off, ``eps max(rows, cols)`` relative, so a rank-deficient ``matrix`` gets the
    minimum-norm solution.
    """
    rows, cols = matrix.shape
    if rows >= cols:
        column = rhs[:, None]
    else:  # gelsy returns the solution in the right-hand side, which needs cols rows
        column = np.zeros((cols, 1))
        column[:rows, 0] = rhs
    small = min(rows, cols)
    solution = lapack.dgelsy(
        matrix,
        column,
        np.zeros(cols, dtype=np.int32),  # no column fixed in front (overwritten by gelsy)
        _EPS * max(rows, cols),
        max(small + 3 * cols + 1, 2 * small + 1),  # the minimum workspace
    )[1]
    return solution[:cols, 0]


def _diagonal(name: str, value: float | Sequence[float] | np.ndarray) -> np.ndarray:
    try:
        out = np.array(np.broadcast_to(np.asarray(value, dtype=float), (6,)))
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} must be a scalar or a sequence of 6 positive numbers, got {value!r}"
        ) from None
    if not np.all(np.isfinite(out)) or np.any(out <= 0.0):
        raise ValueError(f"{name} must be finite and > 0 (a positive definite diagonal), got {out}")
    out.setflags(write=False)
    return out


class JerkBackend(Backend):
    """Momentum-based jerk control (eq. 21 / 24) on the contact-stable parametrisation.

    Gains default to the public code's Gazebo values for iCub 2.5 (see ``docs/jerk.md`` for
    the mapping onto the paper's ``K_p``, ``K_d``).

    Args:
        kp: ``K_p`` (multiplies ``I``), scalar or shape (6,), 1/s^2; default
            ``[50, 50, 10, 5, 5, 5]``.
        kd: ``K_d`` (multiplies ``H~``), scalar or shape (6,), 1/s; ``2 sqrt(kp)`` when None.
        ko: ``K_o``, scalar or shape (6,).
        k_tau: ``K_tau`` of the null-space torque minimisation (two or more contacts), 1/s.
        k_e: Regularisation gain of eq. 24, 1/s, >= 0 (0: no regularisation, ``xi_d`` is then
            not computed).
        k_zeta: ``K_zeta``, scalar or shape (6,), 1/s, > 0: the rate of
            ``zeta_dot = -K_zeta zeta - K_o^-1 H~`` (the paper: 1). It bounds how fast a push
            decays (a real pole in (-K_zeta, 0)) and multiplies the measured momentum rate
            in ``r`` (``c1 = K_d + K_zeta``): an extension, docs/jerk.md.
        xi_dot_bound: Component-wise saturation of ``xi_dot``, 1/s (``math.inf``: none).
        damping: Tikhonov damping ``lambda`` of ``(A Phi)^+``, added to ``(A Phi)(A Phi)^T``
            (units of its entries, N^2 per unit xi^2), >= 0 (0: exact pseudo-inverse).
        tangential: Tangential map of ``phi``, one of ``"paper"``, ``"radial"``.
        margin: Saturation margin of ``phi^-1`` (tanh arguments clamped to ``+-(1 - margin)``),
            in (0, 1).
        touchdown_margin: A starting contact whose measured ``f_z < fz_min + touchdown_margin``
            starts from the default wrench instead of its measurement, N.
        touchdown_fz: Normal force of the default wrench (CoP at the rectangle centre, no
            tangential force or torsion) of a touch-down, N; must be
            ``>= fz_min + touchdown_margin``. At the first step after a reset the default
            normal force is instead the weight shared equally, ``m g / nc``.

    Attributes:
        gains: The law's gains.
        saturation_events: Steps since the last reset in which at least one component of
            ``xi_dot`` was clipped (those steps also report status ``"saturated"``).
        last: Details of the last step, None before the first.

    Raises:
        ValueError: An option is invalid; the message names it.
    """

    name: ClassVar[str] = "jerk"

    def __init__(
        self,
        kp: float | Sequence[float] | np.ndarray = DEFAULT_KP,
        kd: float | Sequence[float] | np.ndarray | None = None,
        ko: float | Sequence[float] | np.ndarray = 1.0,
        k_tau: float = 1.0,
        k_e: float = 0.0,
        k_zeta: float | Sequence[float] | np.ndarray = 1.0,
        xi_dot_bound: float = 10.0,
        damping: float = 1e-5,
        tangential: str = "paper",
        margin: float = 1e-3,
        touchdown_margin: float = 10.0,
        touchdown_fz: float = 50.0,
    ) -> None:
        kp_diag = _diagonal("kp", kp)
        kd_diag = _diagonal("kd", 2.0 * np.sqrt(kp_diag) if kd is None else kd)
        self.gains = JerkGains(
            kp=kp_diag,
            kd=kd_diag,
            ko=_diagonal("ko", ko),
            k_tau=_positive("k_tau", k_tau),
            k_e=_positive("k_e", k_e, allow_zero=True),
            k_zeta=_diagonal("k_zeta", k_zeta),
        )
        self.xi_dot_bound = _positive("xi_dot_bound", xi_dot_bound, allow_inf=True)
        self.damping = _positive("damping", damping, allow_zero=True)
        if tangential not in TANGENTIAL_MAPS:
            raise ValueError(
                f"tangential must be one of {', '.join(TANGENTIAL_MAPS)}, got {tangential!r}"
            )
        self.tangential = tangential
        self.margin = _positive("margin", margin)
        if self.margin >= 1.0:
            raise ValueError(f"margin must be in (0, 1), got {self.margin}")
        self.touchdown_margin = _positive("touchdown_margin", touchdown_margin)
        self.touchdown_fz = _positive("touchdown_fz", touchdown_fz)
        g = self.gains
        # Constant coefficients of r = H_ddot_d - c1 H~_dot - c2 H~ - c3 I - A_dot f_m.
        self._c1, self._c2, self._c3 = g.rate_coefficients
        self._root_damping = math.sqrt(self.damping)
        self.reset()

    def reset(self) -> None:
        """Forget ``xi``, the integral and the contact history (the next step restarts)."""
        self._feet: tuple[str, ...] | None = None
        self._cones: tuple[RectangularContact, ...] = ()
        self._parametrization: Parametrization | None = None
        self._xi = np.zeros(0)
        self._wrench = np.zeros(0)  # phi(xi)
        self._gradient = np.zeros((0, 0))  # Phi(xi)
        self._integral = np.zeros(6)
        self.saturation_events = 0
        self.last: JerkStep | None = None

    # ------------------------------------------------------------------ contact switching
    def _start(
        self, cone: RectangularContact, measured: np.ndarray, default_fz: float
    ) -> tuple[np.ndarray, bool]:
        """Initial ``xi`` of a contact that becomes active, and whether it was defaulted.

        Args:
            cone: The contact's K.
            measured: Its measured wrench, shape (6,).
            default_fz: Normal force of the default wrench, N.
        """
        if measured[2] >= cone.fz_min + self.touchdown_margin:
            return phi_inv(measured, cone, self.tangential, self.margin), False
        self._check_start_force(cone, default_fz)
        xi = np.zeros(6)
        xi[2] = math.log(default_fz - cone.fz_min)
        return xi, True

    def check_contacts(self, contacts: Sequence[RectangularContact], weight: float) -> None:
        """Both default start forces (``touchdown_fz``, and ``m g / nc`` with every contact
        active at the first step) must be >= ``fz_min + touchdown_margin`` of each contact."""
        for cone in contacts:
            for default_fz in (weight / len(contacts), self.touchdown_fz):
                self._check_start_force(cone, default_fz)

    def _check_start_force(self, cone: RectangularContact, default_fz: float) -> None:
        if default_fz < cone.fz_min + self.touchdown_margin:
            raise ValueError(
                f"the default start force ({default_fz} N: touchdown_fz, or m g / nc at the "
                f"first step) must be >= fz_min + touchdown_margin ({cone.fz_min} + "
                f"{self.touchdown_margin} N) of the contact"
            )

    def _align(
        self,
        feet: tuple[str, ...],
        cones: tuple[RectangularContact, ...],
        measured: np.ndarray,
        gravity_wrench: np.ndarray,
    ) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """Re-stack ``xi`` and ``f*`` for a new contact set; returns (started, defaulted).

        A contact that stays active (same foot, same K) keeps its ``xi``; a removed contact's
        block is dropped; an added one starts from :meth:`_start`, whose default normal force
        is ``touchdown_fz`` for a touch-down and the weight shared equally among the contacts
        (``m g / nc``, ``m g = gravity_wrench[2]``) at the first step after a reset.
        ``phi(xi)`` and ``Phi(xi)`` are re-evaluated for the new stack.
        """
        if feet == self._feet and cones == self._cones:
            return (), ()
        if self._feet is None:
            old, default_fz = {}, float(gravity_wrench[2]) / len(feet)
        else:
            old = {foot: k for k, foot in enumerate(self._feet)}
            default_fz = self.touchdown_fz
        xi = np.empty(6 * len(feet))
        started, defaulted = [], []
        for k, (foot, cone) in enumerate(zip(feet, cones, strict=True)):
            block = slice(6 * k, 6 * k + 6)
            j = old.get(foot)
            if j is not None and self._cones[j] == cone:
                xi[block] = self._xi[6 * j : 6 * j + 6]
                continue
            xi[block], is_default = self._start(cone, measured[block], default_fz)
            started.append(foot)
            if is_default:
                defaulted.append(foot)
        self._feet, self._cones, self._xi = feet, cones, xi
        self._parametrization = Parametrization(cones, self.tangential)
        self._wrench, self._gradient = self._parametrization(xi)
        return tuple(started), tuple(defaulted)

    def momentum_loop(self, momentum_gains: MomentumGains) -> LinearLoop:
        """This law's loop (:meth:`JerkGains.momentum_loop`); the momentum task's gains do not
        enter it."""
        return self.gains.momentum_loop()

    # ------------------------------------------------------------------ the law
    def choose(self, request: WrenchRequest) -> WrenchDecision:
        """Integrate ``xi`` one step with the jerk law and return ``f* = phi(xi)``.

        Raises:
            ValueError: ``dt`` is not a positive finite number, the measured wrenches are not
                finite, or the default touch-down wrench is below a contact's threshold.
        """
        start = time.perf_counter()
        dt = request.dt
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"the jerk backend needs a positive finite dt, got {dt!r}")
        measured = request.measured
        if not _kernels.all_finite(measured):  # np.isfinite(measured).all(), ~1 us less
            raise ValueError(f"measured wrenches must be finite, got {measured!r}")
        contacts = request.contacts
        started, defaulted = self._align(
            contacts.feet, request.cones, measured, request.gravity_wrench
        )
        xi, integral = self._xi, self._integral

        build_time = time.perf_counter() - start

        law = self._law_arguments(request)
        assert self._parametrization is not None  # set by _align
        # The whole step (rate, regularisation, saturation, integration, phi and Phi at the new
        # xi) in one compiled call; None when the kernel declines.
        step = _kernels.jerk_step(
            *law,
            xi,
            self.xi_dot_bound,
            dt,
            self._parametrization.constants,
            self._parametrization.radial,
            self.gains.k_e,
            self.margin,
            DEFAULT_FZ_FLOOR,
        )
        if step is None:
            step = self._step_in_parts(request, law)
        (
            clipped,
            error,
            error_rate,
            zeta,
            xi_dot,
            saturated,
            self._xi,
            self._integral,
            self._wrench,
            self._gradient,
            wrenches,
            xi_d,
        ) = step
        any_saturated = clipped > 0
        self.saturation_events += any_saturated
        # tuple.__new__: the fields in order, no Python-level __new__ (docs/bench.md)
        self.last = tuple.__new__(
            JerkStep,
            (
                contacts.feet,
                xi,
                xi_dot,
                saturated,
                xi_d,
                integral,
                error,
                error_rate,
                zeta,
                started,
                defaulted,
                self.gains,
            ),
        )
        status = "saturated" if any_saturated else "solved"
        solve_time = time.perf_counter() - start - build_time
        return tuple.__new__(WrenchDecision, (wrenches, status, 0, build_time, solve_time, ""))

    def _step_in_parts(self, request: WrenchRequest, law: tuple[object, ...]) -> tuple[object, ...]:
        """What ``_kernels.jerk_step`` returns, computed in parts: the rate (compiled, or
        :meth:`reference_rate` when the kernel declines), the regularisation of eq. 24 when
        ``k_e > 0`` (numpy and LAPACK), then the saturation, the integration and ``phi``,
        ``Phi`` at the new ``xi``. The path of the steps the one-call kernel declines, and its
        reference in the tests: where it declined for the rate, the rate kernel declines too
        and :meth:`reference_rate` decides; where ``A`` is rank deficient (``k_e > 0``),
        ``minimum_norm_split`` raises."""
        g, xi = self.gains, self._xi
        error, error_rate, zeta, xi_dot = self._rate(request, law)
        xi_d = None
        if g.k_e > 0.0:
            # Minimum-norm f_d = A^+ (H_dot_d + m g e3), as in the QP and SOCP problems.
            _, rate_d, _ = request.reference.momentum(request.state.mass)
            wrench_d, _ = minimum_norm_split(
                request.contacts.momentum_map, rate_d + request.gravity_wrench
            )
            xi_d = phi_inv(wrench_d, request.cones, self.tangential, self.margin)
            xi_dot -= g.k_e * (xi - xi_d)
        # xi_dot clipped to the bound in place, xi and I integrated (explicit Euler)
        clipped, xi_next, integral_next, saturated = _kernels.jerk_integrate(
            xi, xi_dot, self.xi_dot_bound, request.dt, self._integral, error
        )
        assert self._parametrization is not None  # set by _align
        wrench, gradient = self._parametrization(xi_next)
        step = (clipped, error, error_rate, zeta, xi_dot, saturated, xi_next, integral_next)
        return (*step, wrench, gradient, wrench.copy(), xi_d)

    def _law_arguments(self, request: WrenchRequest) -> tuple[object, ...]:
        """The arguments of ``_kernels.jerk_rate`` (the first ones of ``jerk_step``)."""
        contacts, torques, g, state = request.contacts, request.torques, self.gains, request.state
        reference = request.reference
        return (
            contacts.momentum_map,
            contacts.momentum_map_dot,
            request.measured,
            request.gravity_wrench,
            state.momentum,
            float(state.mass),
            reference.com_velocity,
            reference.angular_momentum,
            reference.com_acceleration,
            reference.angular_momentum_rate,
            reference.com_jerk,
            self._integral,
            g.kp,
            g.kd,
            self._c1,
            self._c2,
            self._c3,
            self._gradient,
            self._root_damping,
            torques.gain,
            torques.offset,
            self._wrench,
            g.k_tau,
        )

    def rate(self, request: WrenchRequest) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(H~, H~_dot, zeta, xi_dot)`` of the law at the current ``xi`` and ``I`` (before
        ``k_e`` and the saturation): the compiled kernel, or :meth:`reference_rate` when it
        declines.

        Args:
            request: The step's request (state, references, contacts, measured wrenches,
                torque map).
        """
        return self._rate(request, self._law_arguments(request))

    def _rate(
        self, request: WrenchRequest, law: tuple[object, ...]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        status, error, error_rate, zeta, xi_dot = _kernels.jerk_rate(*law)
        if status == _kernels.DECLINED:
            return self.reference_rate(request)
        return error, error_rate, zeta, xi_dot

    def reference_rate(
        self, request: WrenchRequest
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """What :meth:`rate` computes, written out with numpy and LAPACK (``dgels``,
        ``dgelsy``): the path for the cases the kernel declines, and its reference in the
        tests. Same argument and returns as :meth:`rate`."""
        contacts, g, state = request.contacts, self.gains, request.state
        measured, a_map = request.measured, contacts.momentum_map
        momentum_d, rate_d, jerk_d = request.reference.momentum(state.mass)
        error = state.momentum - momentum_d
        error_rate = a_map @ measured - request.gravity_wrench - rate_d
        zeta = error_rate + g.kd * error + g.kp * self._integral
        rhs = (
            jerk_d
            - self._c1 * error_rate
            - self._c2 * error
            - self._c3 * self._integral
            - contacts.momentum_map_dot @ measured
        )
        root_damping = self._root_damping * np.eye(6) if self._root_damping > 0.0 else None
        xi_dot, null_basis = _damped_least_squares(a_map @ self._gradient, rhs, root_damping)
        if contacts.size > 6:
            theta_phi = request.torques.gain @ self._gradient
            torque_rate = theta_phi @ xi_dot + g.k_tau * request.torques.torques(self._wrench)
            # w = lstsq(Theta Phi Z, -torque_rate): the sign is moved out of the solve.
            xi_dot -= null_basis @ _least_squares(theta_phi @ null_basis, torque_rate)
        return error, error_rate, zeta, xi_dot
