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

With ``n_f <= 6`` force variables (one foot) ``A Phi`` is not wide: ``(A Phi)^+ r`` is then
the damped least-squares solution itself and there is no null space.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from typing import ClassVar, NamedTuple

import numpy as np
from scipy.linalg import lapack

from wbc.backends.base import Backend, WrenchDecision, WrenchRequest
from wbc.closed_loop import LinearLoop
from wbc.contacts import Contact
from wbc.exceptions import InvalidContactError
from wbc.linalg import row_space_qr
from wbc.parametrization import TANGENTIAL_MAPS, StackedParametrization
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
            shape (n_f,).
        xi_dot: Applied rate (after saturation), 1/s, shape (n_f,).
        saturated: Components of ``xi_dot`` clipped at the bound, bool, shape (n_f,).
        xi_d: Regularisation target (eq. 24), shape (n_f,); None when ``k_e == 0``.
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


def _damped_least_squares(
    matrix: np.ndarray, rhs: np.ndarray, root_damping: float
) -> tuple[np.ndarray, np.ndarray]:
    """``x = M^T (M M^T + lambda 1)^-1 rhs`` and an orthonormal basis of ``ker(M)``.

    ``M`` (6, n); ``x`` minimises ``|M x - rhs|^2 + lambda |x|^2``. For ``n <= 6`` that is the
    least-squares problem ``[M; sqrt(lambda) 1] x = [rhs; 0]`` and ``ker(M)`` is taken as
    empty (``M`` of full column rank, as ``A Phi`` of one contact). A wide ``M`` is first
    reduced with ``M^T = Q [R; 0]`` (:func:`wbc.linalg.row_space_qr`):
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
        root_damping: ``sqrt(lambda)``, 0 for ``lambda = 0``.

    Returns:
        ``x``, shape (n,), and the basis, shape (n, max(n - 6, 0)).
    """
    size = matrix.shape[1]
    if size <= 6:
        reduced, qr = matrix, None
    else:
        qr = row_space_qr(matrix)
        reduced = qr.r.T
    columns = reduced.shape[1]
    if root_damping == 0.0:
        _, solution, info = lapack.dgels(reduced, rhs)
    else:
        _, solution, info = lapack.dgels(
            np.vstack((reduced, root_damping * np.eye(columns))),
            np.concatenate((rhs, np.zeros(columns))),
        )
    basis = np.zeros((size, 0)) if qr is None else qr.null_basis
    if info != 0:  # lambda = 0 and M exactly rank deficient
        return np.linalg.lstsq(matrix, rhs, rcond=None)[0], basis
    x = solution[:columns]
    return (x if qr is None else qr.row_basis @ x), basis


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
        k_limit: Rate at which a contact's normal force is brought under its bound while it is
            released or loaded (:class:`wbc.contacts.ForceLimit`), 1/s: in the null space of
            ``A Phi``, so the momentum law is untouched (docs/jerk.md, "Contact release").
        transfer: At a contact switch, move the wrench of a removed contact (or of an added
            one's measured start) onto the contacts that stay, so that their total, the
            commanded momentum rate, does not jump; False keeps the staying contacts' ``xi``
            as they are (the paper says nothing of it).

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
        k_limit: float = 10.0,
        transfer: bool = True,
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
        self.k_limit = _positive("k_limit", k_limit)
        if not isinstance(transfer, bool):
            raise ValueError(f"transfer must be true or false, got {transfer!r}")
        self.transfer = transfer
        g = self.gains
        # Constant coefficients of r = H_ddot_d - c1 H~_dot - c2 H~ - c3 I - A_dot f_m.
        self._c1, self._c2, self._c3 = g.rate_coefficients
        self._root_damping = math.sqrt(self.damping)
        self.reset()

    def reset(self) -> None:
        """Forget ``xi``, the integral and the contact history (the next step restarts)."""
        self._feet: tuple[str, ...] | None = None
        self._contacts: tuple[Contact, ...] = ()
        self._parametrization: StackedParametrization | None = None
        self._xi = np.zeros(0)
        self._wrench = np.zeros(0)  # phi(xi)
        self._gradient = np.zeros((0, 0))  # Phi(xi)
        self._integral = np.zeros(6)
        self.saturation_events = 0
        self.last: JerkStep | None = None

    def check_contacts(self, contacts: Mapping[str, Contact], weight: float) -> None:
        """Each contact must have a parametrisation with this backend's map, and the default
        start forces (``touchdown_fz``; ``weight / nc`` at the first step) must reach
        ``fz_min + touchdown_margin`` of every contact.

        Raises:
            ValueError: The message names the option and the contact.
        """
        first = weight / max(len(contacts), 1)
        for foot, contact in contacts.items():
            try:
                contact.parametrization(self.tangential)
            except (InvalidContactError, NotImplementedError) as exc:
                raise ValueError(f"contact {foot!r}: {exc}") from None
            for option, force in (("touchdown_fz", self.touchdown_fz), ("m g / nc", first)):
                self._check_start_force(contact, force, f"{option} of contact {foot!r}")

    # ------------------------------------------------------------------ contact switching
    def _start(
        self, contact: Contact, measured: np.ndarray, default_fz: float, tangential: str
    ) -> tuple[np.ndarray, bool]:
        """Initial ``xi`` of a contact that becomes active, and whether it was defaulted.

        Args:
            contact: The contact.
            measured: Its measured force variables, shape (size,).
            default_fz: Normal force of the default wrench, N.
            tangential: The tangential map.
        """
        parametrization = contact.parametrization(tangential)
        if contact.normal_force(measured) >= contact.fz_min + self.touchdown_margin:
            return parametrization.inverse(measured, self.margin), False
        self._check_start_force(contact, default_fz)
        return parametrization.inverse(contact.nominal(default_fz), self.margin), True

    def _check_start_force(
        self, contact: Contact, default_fz: float, which: str = "touchdown_fz, or m g / nc"
    ) -> None:
        """A default start force below ``fz_min + touchdown_margin`` is a ValueError."""
        if default_fz < contact.fz_min + self.touchdown_margin:
            raise ValueError(
                f"the default start force ({default_fz:g} N: {which}) must be >= fz_min + "
                f"touchdown_margin ({contact.fz_min:g} + {self.touchdown_margin:g} N)"
            )

    def _align(
        self, request: WrenchRequest, measured: np.ndarray
    ) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """Re-stack ``xi`` and ``f*`` for a new contact set; returns (started, defaulted).

        A contact that stays active (same foot, same K) keeps its ``xi``; a removed contact's
        block is dropped; an added one starts from :meth:`_start` (its measured wrench, scaled
        down to the contact's normal-force bound if it has one), whose default normal force
        is ``touchdown_fz`` for a touch-down and the weight shared equally among the contacts
        (``m g / nc``, ``m g = gravity_wrench[2]``) at the first step after a reset. With
        :attr:`transfer`, the staying contacts then take the removed contacts' wrench and give
        up the added ones' (:meth:`_transfer`). ``phi(xi)`` and ``Phi(xi)`` are re-evaluated
        for the new stack.
        """
        contacts = request.contacts
        feet, active = contacts.feet, contacts.contacts
        if feet == self._feet and active == self._contacts:
            return (), ()
        old: dict[str, tuple[Contact, np.ndarray, np.ndarray]] = {}
        if self._feet is None:
            default_fz = float(request.gravity_wrench[2]) / len(feet)
        else:
            blocks = zip(self._blocks(self._xi), self._blocks(self._wrench), strict=True)
            for foot, contact, (xi, wrench) in zip(self._feet, self._contacts, blocks, strict=True):
                old[foot] = (contact, xi, wrench)
            default_fz = self.touchdown_fz
        new_blocks, started, defaulted = [], [], []
        starts = zip(feet, active, contacts.blocks(measured), request.limits, strict=True)
        for foot, contact, block, limit in starts:
            kept = old.pop(foot, None)
            if kept is not None and kept[0] == contact:
                new_blocks.append(kept[1])
                continue
            fz = contact.normal_force(block)
            if limit is not None and fz > limit.value:  # a contact under a bound starts at it
                block = block * (limit.value / fz)
            xi, is_default = self._start(contact, block, default_fz, self.tangential)
            new_blocks.append(xi)
            started.append(foot)
            if is_default:
                defaulted.append(foot)
        had_contacts = self._feet is not None
        self._feet, self._contacts, self._xi = feet, active, np.concatenate(new_blocks)
        self._offsets = contacts.offsets
        self._parametrization = StackedParametrization(active, self.tangential)
        if self.transfer and had_contacts and len(started) < len(feet):
            self._transfer(request, started, old)
        self._wrench, self._gradient = self._parametrization(self._xi)
        return tuple(started), tuple(defaulted)

    def _transfer(
        self,
        request: WrenchRequest,
        started: list[str],
        removed: dict[str, tuple[Contact, np.ndarray, np.ndarray]],
    ) -> None:
        """Keep the contacts' total wrench across a switch: the staying contacts ``S`` change
        by ``A_S^+ (sum_removed A_k f_k - sum_added A_k f_k)`` (minimum norm), ``f_k`` the
        removed contacts' last ``f*`` and the added ones' start, then ``xi_S = phi^-1``."""
        assert self._parametrization is not None  # set by _align
        contacts, state = request.contacts, request.state
        wrench = self._parametrization(self._xi)[0]  # the added contacts' starts
        moved = np.zeros(6)
        for foot, (contact, _, last) in removed.items():
            frame = state.feet[foot]
            a_k = contact.restrict(
                frame.jacobian, frame.jdot_v, frame.wrench_to_momentum, frame.wrench_to_momentum_dot
            )[2]
            moved += a_k @ last
        staying = np.ones(contacts.size, dtype=bool)
        for foot, start, end in zip(
            contacts.feet, contacts.offsets, contacts.offsets[1:], strict=False
        ):
            if foot in started:
                moved -= contacts.momentum_map[:, start:end] @ wrench[start:end]
                staying[start:end] = False
        wrench[staying] += np.linalg.lstsq(contacts.momentum_map[:, staying], moved, rcond=None)[0]
        parts = zip(
            contacts.feet,
            self._parametrization.parts,
            contacts.offsets,
            contacts.offsets[1:],
            strict=False,
        )
        for foot, part, start, end in parts:
            if foot not in started:
                self._xi[start:end] = part.inverse(wrench[start:end], self.margin)

    def _blocks(self, values: np.ndarray) -> list[np.ndarray]:
        """The blocks of the current contacts in stacked ``values``."""
        return [values[a:b] for a, b in zip(self._offsets, self._offsets[1:], strict=False)]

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
        if not np.isfinite(measured).all():
            raise ValueError(f"measured wrenches must be finite, got {measured!r}")
        started, defaulted = self._align(request, measured)
        assert self._parametrization is not None  # set by _align
        xi, integral = self._xi, self._integral
        build_time = time.perf_counter() - start

        error, error_rate, zeta, primary, torque_term = self._rate_parts(request)
        g = self.gains
        xi_d = None
        fallback = ""
        if not (np.isfinite(primary + torque_term).all() and np.isfinite(error).all()):
            # non-finite request data (a NaN reference or state): hold xi, f* = phi(xi)
            fallback = "non-finite law (a NaN or inf in the request); held xi"
            primary, torque_term, error = np.zeros_like(xi), np.zeros_like(xi), np.zeros(6)
        elif g.k_e > 0.0:
            # Minimum-norm f_d = A^+ (H_dot_d + m g e3), as in the QP and SOCP problems.
            target = request.momentum.reference.rate + request.gravity_wrench
            wrench_d = np.linalg.lstsq(request.contacts.momentum_map, target, rcond=None)[0]
            xi_d = self._parametrization.inverse(wrench_d, self.margin)
            primary = primary - g.k_e * (xi - xi_d)
        xi_dot, saturated = self._saturate(primary, torque_term)
        self._xi = xi + dt * xi_dot
        self._integral = integral + dt * error
        self._wrench, self._gradient = self._parametrization(self._xi)
        any_saturated = bool(saturated.any())
        self.saturation_events += any_saturated
        self.last = JerkStep(
            feet=request.contacts.feet,
            xi=xi,
            xi_dot=xi_dot,
            saturated=saturated,
            xi_d=xi_d,
            integral=integral,
            error=error,
            error_rate=error_rate,
            zeta=zeta,
            started=started,
            defaulted=defaulted,
            gains=g,
        )
        return WrenchDecision(
            wrenches=self._wrench.copy(),
            status="invalid request" if fallback else "saturated" if any_saturated else "solved",
            build_time=build_time,
            solve_time=time.perf_counter() - start - build_time,
            fallback=fallback,
        )

    def _saturate(
        self, primary: np.ndarray, torque_term: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``xi_dot`` within ``+-xi_dot_bound``, the torque term giving way first.

        The largest ``alpha`` in ``[0, 1]`` with ``|primary + alpha torque_term| <=`` the bound
        (on the components that ``primary`` alone leaves inside it) scales the null-space torque
        term; what ``primary`` still exceeds is clipped. While nothing is clipped, ``A Phi
        xi_dot = r`` holds exactly: the momentum law is kept and the joint-torque decrease of
        Appendix II is slowed instead (clipping the sum, component by component, would
        break both).

        Returns:
            ``xi_dot`` and the components the unscaled sum would have exceeded the bound in.
        """
        bound = self.xi_dot_bound
        total = primary + torque_term
        saturated = np.abs(total) > bound
        if not saturated.any():
            return total, saturated
        free = (np.abs(primary) <= bound) & (torque_term != 0.0)
        room = np.where(torque_term > 0.0, bound - primary, -bound - primary)
        alpha = min(1.0, float(np.min(room[free] / torque_term[free], initial=1.0)))
        return np.clip(primary + max(alpha, 0.0) * torque_term, -bound, bound), saturated

    def rate(self, request: WrenchRequest) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(H~, H~_dot, zeta, xi_dot)`` of the law (eq. 21, 31-33) at the current ``xi`` and
        ``I``, before ``k_e`` and the saturation.

        Args:
            request: The step's request (state, momentum reference, contacts, measured
                wrenches, torque map).
        """
        error, error_rate, zeta, primary, torque_term = self._rate_parts(request)
        return error, error_rate, zeta, primary + torque_term

    def _rate_parts(
        self, request: WrenchRequest
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """What :meth:`rate` computes, with ``xi_dot`` in two parts: the momentum law and the
        normal-force bounds, and the null-space term of the joint torques (Appendix II)."""
        contacts, g, state = request.contacts, self.gains, request.state
        measured, a_map = request.measured, contacts.momentum_map
        reference = request.momentum.reference
        error = state.momentum - reference.momentum
        error_rate = a_map @ measured - request.gravity_wrench - reference.rate
        zeta = error_rate + g.kd * error + g.kp * self._integral
        rhs = (
            reference.jerk
            - self._c1 * error_rate
            - self._c2 * error
            - self._c3 * self._integral
            - contacts.momentum_map_dot @ measured
        )
        xi_dot, null_basis = _damped_least_squares(a_map @ self._gradient, rhs, self._root_damping)
        if null_basis.shape[1]:
            xi_dot, null_basis = self._limit_loads(request, xi_dot, null_basis)
        torque_term = np.zeros_like(xi_dot)
        if null_basis.shape[1]:
            theta_phi = request.torques.gain @ self._gradient
            torque_rate = theta_phi @ xi_dot + g.k_tau * request.torques.torques(self._wrench)
            # w = lstsq(Theta Phi Z, -torque_rate): the sign is moved out of the solve.
            torque_term = -null_basis @ _least_squares(theta_phi @ null_basis, torque_rate)
        return error, error_rate, zeta, xi_dot, torque_term

    def _limit_loads(
        self, request: WrenchRequest, xi_dot: np.ndarray, null_basis: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Bring the normal force of every contact above its bound down to it, in the null
        space ``Z`` of ``A Phi`` (the momentum rate is untouched).

        For the contacts ``j`` with ``f_z,j > L_j`` (:class:`wbc.contacts.ForceLimit`), with
        ``c_j = e_j^T Phi`` the rate of ``f_z,j`` per unit ``xi_dot``: ``xi_dot += Z w``,
        ``w`` the minimum-norm solution of ``(C Z) w = d - C xi_dot``,
        ``d_j = L_dot_j - k_limit (f_z,j - L_j)``. The remaining freedom, ``Z`` times a basis
        of ``ker(C Z)``, is returned for the torque term.
        """
        contacts, limits = request.contacts, request.limits
        over = tuple(
            limit is not None and contact.normal_force(block) > limit.value
            for contact, block, limit in zip(
                contacts.contacts, contacts.blocks(self._wrench), limits, strict=True
            )
        )
        if not any(over):
            return xi_dot, null_basis
        rows = contacts.normal_rows(over)
        bounds = [b for b, flag in zip(limits, over, strict=True) if flag and b is not None]
        force = rows @ self._wrench
        target = np.array([b.rate for b in bounds]) - self.k_limit * (
            force - np.array([b.value for b in bounds])
        )
        rate_rows = rows @ self._gradient
        reduced = rate_rows @ null_basis
        xi_dot = (
            xi_dot
            + null_basis @ np.linalg.lstsq(reduced, target - rate_rows @ xi_dot, rcond=None)[0]
        )
        return xi_dot, null_basis @ row_space_qr(reduced).null_basis
