"""CoP sensitivity of the iCub at static two-feet equilibria, for every controller backend.

The analogue on the real robot of the four-bar study (supplementary material of Romano et al.,
Sect. D-G; ``/work/shared/seeds/000_1f6f53c5b45ea3c1.txt``).

**Path.** :func:`lean_configuration` is a one-dimensional path ``q = chi(xi)`` of static
two-feet configurations: both soles stay exactly at their poses of
:func:`wbc.robot.model.standing_configuration` (home posture: flat, level, on the ground), the
pelvis keeps its orientation, its height and its forward position and translates sideways; the
arms, torso and neck keep the home posture. The minimal coordinate is, as in Sect. G,

    ``xi = q_l_hip_roll - q_l_hip_roll(home)``  (rad; the home value is 0)

i.e. the left hip roll, the analogue of the four-bar's ``q1``. The remaining 11 leg joints
(both hip pitch, hip yaw, knee, ankle pitch and ankle roll, and the right hip roll) and the
lateral base position follow from the closed chain (both soles' 6-D poses fixed: 12 equations,
12 unknowns, solved by Newton's method). ``xi > 0`` moves the pelvis and the CoM towards -y
(over the right foot). The plain recipe "hip roll +xi, ankle roll -xi" does *not* keep the
soles in place on the iCub: its hip-roll axis is pitched by the hip pitch (0.45 rad at home)
while the ankle-roll axis is horizontal, so that recipe tilts the soles and slides one foot
relative to the other by millimetres; along ``chi`` the knees straighten slightly (the legs
lengthen as the pelvis moves sideways at constant height) and the hip yaw compensates the
pitched hip-roll axis.

**Force distributions.** At each ``chi(xi)`` with ``v = 0`` and references holding the current
CoM and posture (``H_dot* = 0``, target ``b = m g e3``):

* ``qp``, ``socp``: one :meth:`wbc.backends.Controller.step`;
* ``jerk``: :meth:`~wbc.backends.Controller.step` once from the minimum-norm wrench as the
  measurement, then the backend's law iterated on that step's request (built by the
  Controller, see :class:`_RequestRecorder`) with ``measured`` = the previous ``f*``, until
  ``max |f_k - f_(k-1)| / dt`` is below ``jerk_rate_tol`` or ``jerk_max_iterations`` is hit.
  The state does not move, so every Controller-built request is the same except for
  ``measured``; iterating ``choose`` on it is what repeated ``Controller.step`` calls compute
  (a test checks that) at a third of the cost;
* ``min_wrench_norm``: ``f = A^+ m g e3`` (SI units: moments weighted with 1 m);
* ``min_joint_torque``: ``f = A^+ b + N_A f0`` minimising ``||tau(f)||`` with the eq. 23 torque
  map of :mod:`wbc.torques` (the one the QP and SOCP backends minimise), without cones.

Per foot: ``f_z / (m g)``, the CoP in the sole frame (``CoP_x = -M_y / f_z``,
``CoP_y = M_x / f_z``, :meth:`wbc.contacts.RectangularContact.cop`) and the sensitivity
``eta = d CoP_y / d xi`` (m/rad, Definition 2 with ``Z = d chi / d xi``) by second-order
finite differences on the ``xi`` grid (:func:`numpy.gradient`); :func:`local_sensitivity`
gives central differences with any step.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, ClassVar, NamedTuple

import numpy as np
import pandas as pd
import pinocchio as pin
from matplotlib.figure import Figure
from scipy.spatial import ConvexHull

from wbc.backends import Backend, Controller, WrenchDecision, WrenchRequest, make_backend
from wbc.backends.wrench_problem import build_wrench_problem
from wbc.contacts import RectangularContact
from wbc.exceptions import ConfigError
from wbc.robot import Robot, RobotConfig, RobotModel, load_robot, standing_configuration
from wbc.robot.model import GRAVITY, RobotState, base_rotation
from wbc.tasks import References

__all__ = [
    "BACKENDS",
    "COLUMNS",
    "FEET",
    "REFERENCE_CRITERIA",
    "SUMMARY_COLUMNS",
    "XI_JOINT",
    "LeanPoint",
    "StaticSample",
    "cone_activity",
    "default_contacts",
    "figure_backend_cop",
    "icub_backend_sensitivity",
    "lean_configuration",
    "local_sensitivity",
    "summary",
    "write_compare_table",
    "xi_grid",
]

#: Controller backends evaluated by default.
BACKENDS: tuple[str, ...] = ("qp", "socp", "jerk")
#: Reference criteria computed directly (no backend).
REFERENCE_CRITERIA: tuple[str, ...] = ("min_wrench_norm", "min_joint_torque")
#: Options of each backend unless overridden: the solvers of the comparison.
DEFAULT_BACKEND_OPTIONS: Mapping[str, Mapping[str, Any]] = {
    "qp": {"solver": "daqp"},
    "socp": {"solver": "clarabel"},
    "jerk": {},
}
#: The two feet, in stacking order, and their column suffixes.
FEET: tuple[tuple[str, str], ...] = (("left", "L"), ("right", "R"))
#: The joint whose displacement from home is the minimal coordinate ``xi``.
XI_JOINT = "l_hip_roll"
#: Default grid of ``xi``, rad, and its number of samples.
XI_RANGE: tuple[float, float] = (-0.15, 0.15)
N_XI = 31
#: Control period of the controllers, s (the scenarios' 100 Hz).
DT = 0.01
#: The jerk iteration stops when ``max |f_k - f_(k-1)| / dt`` is below this, N/s (N m/s); the
#: distance to the fixed point is then about this divided by ``K_tau`` (1/s).
JERK_RATE_TOL = 1e-4
#: Cap on the jerk iterations per equilibrium (50 s of controller time at 100 Hz).
JERK_MAX_ITERATIONS = 5000
#: Default step of the central differences giving ``eta``, rad.
ETA_STEP = 1e-3
#: Newton tolerance on the sole-pose residual (m and rad) and iteration cap of the path.
IK_TOL = 1e-11
IK_MAX_ITERATIONS = 30
#: Largest xi increment of the continuation from home used when no start is given, rad.
IK_CONTINUATION_STEP = 0.05

#: Columns of :func:`icub_backend_sensitivity`, in order.
COLUMNS: tuple[str, ...] = (
    "backend",
    "xi",
    "com_y",
    "fz_L",
    "fz_R",
    "cop_L_x",
    "cop_L_y",
    "cop_R_x",
    "cop_R_y",
    "eta_L",
    "eta_R",
    "tau_norm",
    "balance_residual",
    "k_margin",
    "status",
    "iterations",
    "converged",
    "wrench_rate",
)
#: Columns of :func:`summary`, in order.
SUMMARY_COLUMNS: tuple[str, ...] = (
    "backend",
    "max_abs_eta_L",
    "max_abs_eta_R",
    "mean_abs_eta",
    "min_fz",
    "max_abs_cop_y",
    "min_k_margin",
    "all_converged",
    "max_iterations",
)
_LEG_PREFIXES = ("l_hip", "l_knee", "l_ankle", "r_hip", "r_knee", "r_ankle")


class LeanPoint(NamedTuple):
    """One configuration of the path ``chi``.

    Attributes:
        xi: Minimal coordinate (left hip roll minus its home value), rad.
        q: Configuration (pinocchio order), shape (nq,).
        com: Centre of mass, world, m, shape (3,).
        iterations: Newton iterations used.
        residual: Largest sole-pose error left, ``max |log6(target^-1 pose)|`` (m and rad).
    """

    xi: float
    q: np.ndarray
    com: np.ndarray
    iterations: int
    residual: float


class StaticSample(NamedTuple):
    """The wrenches one criterion produces at one static equilibrium.

    Attributes:
        wrenches: ``f`` of the left then the right sole, sole frames, N and N m, shape (12,).
        status: Solver or iteration status (``"solved"`` when all went well).
        iterations: Solver iterations (qp, socp), law iterations (jerk), 0 otherwise.
        converged: Solved without fallback (qp, socp), converged within the cap (jerk), True
            for the closed-form references.
        wrench_rate: jerk: ``max |f_k - f_(k-1)| / dt`` at the last iteration, N/s (N m/s);
            NaN otherwise.
    """

    wrenches: np.ndarray
    status: str
    iterations: int
    converged: bool
    wrench_rate: float


class _RequestRecorder(Backend):
    """Delegates to ``inner`` and keeps the last request the Controller built."""

    name: ClassVar[str] = "request-recorder"

    def __init__(self, inner: Backend) -> None:
        self.inner = inner
        self.request: WrenchRequest | None = None

    def reset(self) -> None:
        self.inner.reset()
        self.request = None

    def choose(self, request: WrenchRequest) -> WrenchDecision:
        self.request = request
        return self.inner.choose(request)


class _MinimumNorm(Backend):
    """Returns ``A^+ b`` (a stand-in so that a Controller builds the reference request)."""

    name: ClassVar[str] = "min_wrench_norm"

    def choose(self, request: WrenchRequest) -> WrenchDecision:
        target = request.momentum.wrench
        wrenches = np.linalg.pinv(request.contacts.momentum_map) @ target
        return WrenchDecision(wrenches, "solved", 0, 0.0, 0.0)


# ---------------------------------------------------------------------------- the path chi
class _Path:
    """The closed-chain solver of ``chi`` for one model (targets and index maps cached)."""

    def __init__(self, model: RobotModel, contacts: Mapping[str, RectangularContact]) -> None:
        names = model.joint_names
        missing = [j for j in (XI_JOINT, "r_hip_roll") if j not in names]
        if missing or {foot for foot, _ in FEET} - set(model.foot_names):
            raise ConfigError(
                f"the lean path needs the feet 'left' and 'right' and the joints {XI_JOINT!r}, "
                f"'r_hip_roll' (robot feet {model.foot_names}, missing joints {missing})"
            )
        self.model = model
        self.home = standing_configuration(model)
        self.targets = model.foot_poses(self.home)
        self.rotation = base_rotation(self.home)
        free = [j for j in names if j.startswith(_LEG_PREFIXES) and j != XI_JOINT]
        self.free_q = np.array([model.q_index[names.index(j)] for j in free])
        self.free_v = np.array([model.v_index[names.index(j)] for j in free])
        self.xi_index = int(model.q_index[names.index(XI_JOINT)])
        pm = model.model
        self.lower = pm.lowerPositionLimit[model.q_index]
        self.upper = pm.upperPositionLimit[model.q_index]
        corners = []
        for foot, _ in FEET:
            cone, pose = contacts[foot], self.targets[foot]
            for x in cone.x:
                for y in cone.y:
                    corners.append(pose.act(np.array([x, y, 0.0]))[:2])
        self.support = ConvexHull(np.array(corners)).equations

    def residual(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sole-pose errors (12,) and their Jacobian (12, 12) w.r.t. (base y, free joints)."""
        pm, data = self.model.model, self.model.data
        pin.forwardKinematics(pm, data, q)
        pin.updateFramePlacements(pm, data)
        pin.computeJointJacobians(pm, data, q)
        errors, rows = [], []
        for foot, _ in FEET:
            fid = self.model.foot_frame_ids[foot]
            error = self.targets[foot].actInv(data.oMf[fid])
            jac = pin.getFrameJacobian(pm, data, fid, pin.LOCAL)
            # q[:3] is the world position; the base twist is in the base frame.
            columns = np.column_stack([jac[:, :3] @ self.rotation.T[:, 1], jac[:, self.free_v]])
            errors.append(pin.log6(error).vector)
            rows.append(pin.Jlog6(error) @ columns)
        return np.concatenate(errors), np.vstack(rows)

    def _newton(self, xi: float, start: np.ndarray) -> tuple[np.ndarray, int, float]:
        """Newton on the sole poses at ``xi`` from ``start``: ``(q, iterations, residual)``."""
        q = start.copy()
        q[self.xi_index] = self.home[self.xi_index] + xi
        residual, iteration = math.inf, 0
        for iteration in range(IK_MAX_ITERATIONS + 1):
            errors, jacobian = self.residual(q)
            residual = float(np.abs(errors).max())
            if residual <= IK_TOL or iteration == IK_MAX_ITERATIONS:
                break
            if not np.isfinite(errors).all():
                break
            try:
                step = np.linalg.solve(jacobian, -errors)
            except np.linalg.LinAlgError:
                break
            q[1] += step[0]
            q[self.free_q] += step[1:]
        return q, iteration, residual

    def solve(self, xi: float, start: np.ndarray | None = None) -> LeanPoint:
        """``chi(xi)``, from ``start`` (a nearby configuration of the path) or, when None, by
        continuation from home in steps of at most :data:`IK_CONTINUATION_STEP`.

        Raises:
            ConfigError: No solution, a joint beyond its limits, or the CoM outside the
                support polygon at ``xi`` (the message names ``xi``).
        """
        if start is None:
            start = self.home
            count = math.ceil(abs(xi) / IK_CONTINUATION_STEP)
            for value in np.linspace(0.0, xi, count + 1)[1:-1]:
                candidate, _, residual = self._newton(float(value), start)
                if not residual <= IK_TOL:
                    break
                start = candidate
        q, iteration, residual = self._newton(xi, start)
        if not residual <= IK_TOL:
            raise ConfigError(
                f"xi = {xi:.4g} rad: no configuration keeps both soles flat at their standing "
                f"poses with the pelvis level at its height (sole-pose residual "
                f"{residual:.2e} after {iteration} Newton iterations); reduce the xi range"
            )
        self._check(xi, q)
        com = pin.centerOfMass(self.model.model, self.model.data, q).copy()
        inside = self.support[:, :2] @ com[:2] + self.support[:, 2]
        if inside.max() > 0.0:
            raise ConfigError(
                f"xi = {xi:.4g} rad: the CoM ({com[0]:.4f}, {com[1]:.4f}) m leaves the support "
                f"polygon of the two contact rectangles by {inside.max():.4f} m (no static "
                "two-feet equilibrium); reduce the xi range"
            )
        return LeanPoint(float(xi), q, com, iteration, residual)

    def _check(self, xi: float, q: np.ndarray) -> None:
        """Joint limits and level soles (ConfigError naming xi otherwise)."""
        s = q[self.model.q_index]
        outside = (s < self.lower - 1e-12) | (s > self.upper + 1e-12)
        if outside.any():
            joints = ", ".join(
                f"{self.model.joint_names[k]} = {s[k]:.4f} rad (limits [{self.lower[k]:.4f}, "
                f"{self.upper[k]:.4f}])"
                for k in np.flatnonzero(outside)
            )
            raise ConfigError(
                f"xi = {xi:.4g} rad: keeping both soles flat needs joints beyond their limits: "
                f"{joints}; reduce the xi range"
            )
        for foot, pose in self.model.foot_poses(q).items():
            tilt = float(np.linalg.norm(pose.rotation - self.targets[foot].rotation))
            shift = float(np.abs(pose.translation - self.targets[foot].translation).max())
            if tilt > 1e-8 or shift > 1e-8:  # pragma: no cover - guaranteed by the Newton tol
                raise ConfigError(
                    f"xi = {xi:.4g} rad: the {foot} sole is not level at its standing pose "
                    f"(tilt {tilt:.1e}, shift {shift:.1e} m)"
                )


def default_contacts(config: RobotConfig) -> dict[str, RectangularContact]:
    """The default set K of every foot: the paper's coefficients (mu 1/3, mu_z 1/75,
    fz_min 10 N) on the config's sole rectangles, without CoP margin."""
    return {name: RectangularContact(x=f.x, y=f.y) for name, f in config.feet.items()}


def _load(robot: str | Path | Robot) -> Robot:
    return robot if isinstance(robot, Robot) else load_robot(robot)


def lean_configuration(
    robot: str | Path | Robot,
    xi: float,
    contacts: Mapping[str, RectangularContact] | None = None,
) -> LeanPoint:
    """The configuration ``chi(xi)`` of the lean path (see the module docstring).

    Args:
        robot: Robot config name, YAML path, or a loaded :class:`~wbc.robot.Robot`.
        xi: Left hip roll minus its home value, rad.
        contacts: Contact rectangles spanning the support polygon; the config's sole
            rectangles when None.

    Raises:
        ConfigError: (a ValueError) ``xi`` is not finite, the soles cannot both stay flat at
            their standing poses, a joint would leave its limits, or the CoM would leave the
            support polygon; the message names ``xi``.
    """
    loaded = _load(robot)
    path = _Path(loaded.model, dict(contacts or default_contacts(loaded.config)))
    return path.solve(_finite_xi(xi))


def _finite_xi(xi: float) -> float:
    try:
        value = float(xi)
    except (TypeError, ValueError):
        raise ConfigError(f"xi must be a real number (rad), got {xi!r}") from None
    if not math.isfinite(value):
        raise ConfigError(f"xi must be finite (rad), got {value}")
    return value


def xi_grid(xi_range: tuple[float, float] = XI_RANGE, n: int = N_XI) -> np.ndarray:
    """``n`` evenly spaced ``xi`` in ``xi_range`` (rad), shape (n,).

    Raises:
        ConfigError: The range is not increasing or ``n < 3``.
    """
    low, high = (_finite_xi(v) for v in xi_range)
    if not low < high:
        raise ConfigError(f"the xi range must be increasing, got {xi_range!r}")
    if isinstance(n, bool) or int(n) != n or n < 3:
        raise ConfigError(f"the number of xi samples must be an integer >= 3, got {n!r}")
    return np.linspace(low, high, int(n))


# ---------------------------------------------------------------------------- criteria
class _Evaluator:
    """Controllers and options shared by every equilibrium of one study."""

    def __init__(
        self,
        robot: Robot,
        backends: Sequence[str],
        criteria: Sequence[str],
        contacts: Mapping[str, RectangularContact] | None,
        backend_options: Mapping[str, Mapping[str, Any]] | None,
        dt: float,
        jerk_rate_tol: float,
        jerk_max_iterations: int,
    ) -> None:
        backends, criteria = tuple(backends), tuple(criteria)
        for label, names in (("backends", backends), ("reference criteria", criteria)):
            if len(set(names)) != len(names):
                raise ConfigError(f"{label} listed twice: {list(names)}")
        unknown = set(criteria) - set(REFERENCE_CRITERIA)
        if unknown:
            raise ConfigError(
                f"unknown reference criteria {sorted(unknown)}; available: "
                f"{', '.join(REFERENCE_CRITERIA)}"
            )
        if not backends and not criteria:
            raise ConfigError("give at least one backend or reference criterion")
        options = {**DEFAULT_BACKEND_OPTIONS, **(backend_options or {})}
        extra = set(backend_options or {}) - set(backends)
        if extra:
            raise ConfigError(f"backend_options given for backends not run: {sorted(extra)}")
        if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0.0):
            raise ConfigError(f"dt must be a positive finite number (s), got {dt!r}")
        if not (isinstance(jerk_rate_tol, int | float) and jerk_rate_tol > 0.0):
            raise ConfigError(f"jerk_rate_tol must be > 0 (N/s), got {jerk_rate_tol!r}")
        if isinstance(jerk_max_iterations, bool) or not (
            isinstance(jerk_max_iterations, int) and jerk_max_iterations >= 1
        ):
            raise ConfigError(
                f"jerk_max_iterations must be an integer >= 1, got {jerk_max_iterations!r}"
            )
        self.robot = robot
        self.model = robot.model
        self.contacts = dict(contacts or default_contacts(robot.config))
        self.path = _Path(self.model, self.contacts)
        self.feet = tuple(foot for foot, _ in FEET)
        self.dt = float(dt)
        self.jerk_rate_tol = float(jerk_rate_tol)
        self.jerk_max_iterations = jerk_max_iterations
        # make_backend raises the registry's BackendNotFoundError for an unknown name.
        self.controllers = {
            name: Controller(
                self.model,
                _RequestRecorder(make_backend(name, **dict(options.get(name, {})))),
                self.contacts,
            )
            for name in backends
        }
        self.reference = Controller(self.model, _RequestRecorder(_MinimumNorm()), self.contacts)
        self.criteria = criteria
        self.weight = self.model.mass * GRAVITY

    def labels(self) -> tuple[str, ...]:
        return (*self.controllers, *self.criteria)

    def state(self, point: LeanPoint) -> tuple[RobotState, References]:
        state = self.model.snapshot(point.q, np.zeros(self.model.nv))
        return state, References.hold(state.com, state.s)

    def _request(self, state: RobotState, reference: References) -> WrenchRequest:
        """The request a Controller builds at this static state (reference controller)."""
        self.reference.reset()
        start = {foot: np.zeros(6) for foot in self.feet}
        self.reference.step(state, start, reference, self.feet, self.dt)
        recorder = self.reference.backend
        assert isinstance(recorder, _RequestRecorder) and recorder.request is not None
        return recorder.request

    def evaluate(
        self, point: LeanPoint, starts: Mapping[str, np.ndarray] | None = None
    ) -> dict[str, tuple[StaticSample, WrenchRequest]]:
        """Every criterion's wrenches at ``chi(xi)``, with the request they are judged by.

        Args:
            point: The equilibrium.
            starts: Per backend, the measured wrench (12,) of its first step (the jerk starts
                from it); the minimum-norm wrench when absent.
        """
        state, reference = self.state(point)
        request = self._request(state, reference)
        target = request.momentum.wrench
        momentum_map = request.contacts.momentum_map
        min_norm = np.linalg.pinv(momentum_map) @ target
        starts = starts or {}
        out: dict[str, tuple[StaticSample, WrenchRequest]] = {}
        for name, controller in self.controllers.items():
            start = starts.get(name, min_norm)
            out[name] = (self._backend(name, controller, state, reference, start), request)
        if "min_wrench_norm" in self.criteria:
            out["min_wrench_norm"] = (StaticSample(min_norm, "solved", 0, True, math.nan), request)
        if "min_joint_torque" in self.criteria:
            problem = build_wrench_problem(momentum_map, target, request.torques, 0.0, 0.0)
            sample = StaticSample(problem.offset, "solved", 0, True, math.nan)
            out["min_joint_torque"] = (sample, request)
        return out

    def cop_y(self, sample: StaticSample) -> np.ndarray:
        """``(CoP_y,L, CoP_y,R)`` of a sample, m, shape (2,)."""
        return np.array(
            [
                float(self.contacts[foot].cop(sample.wrenches[6 * k : 6 * k + 6])[1])
                for k, (foot, _) in enumerate(FEET)
            ]
        )

    def eta(
        self,
        point: LeanPoint,
        centre: Mapping[str, tuple[StaticSample, WrenchRequest]],
        step: float,
    ) -> dict[str, np.ndarray]:
        """Central differences ``(CoP_y(xi + h) - CoP_y(xi - h)) / 2h`` of every criterion.

        The jerk starts at ``xi +- h`` from its converged wrench at ``xi``.

        Returns:
            Per criterion, ``(eta_L, eta_R)`` in m/rad, shape (2,).
        """
        starts = {name: sample.wrenches for name, (sample, _) in centre.items()}
        sides = []
        for value in (point.xi - step, point.xi + step):
            side = self.evaluate(self.path.solve(value, point.q), starts)
            sides.append({name: self.cop_y(sample) for name, (sample, _) in side.items()})
        return {name: (sides[1][name] - sides[0][name]) / (2.0 * step) for name in centre}

    def _backend(
        self,
        name: str,
        controller: Controller,
        state: RobotState,
        reference: References,
        start: np.ndarray,
    ) -> StaticSample:
        """One step from rest (qp, socp), iterated to convergence for the jerk."""
        controller.reset()
        measured = {foot: start[6 * k : 6 * k + 6] for k, foot in enumerate(self.feet)}
        output = controller.step(state, measured, reference, self.feet, self.dt)
        wrenches = np.concatenate([output.wrenches[foot] for foot in self.feet])
        diagnostics = output.diagnostics
        if name != "jerk":
            return StaticSample(
                wrenches,
                diagnostics.status,
                diagnostics.iterations,
                not diagnostics.fallback,
                math.nan,
            )
        return self._iterate_jerk(controller, start, wrenches, diagnostics.status)

    def _iterate_jerk(
        self, controller: Controller, start: np.ndarray, wrenches: np.ndarray, status: str
    ) -> StaticSample:
        recorder = controller.backend
        assert isinstance(recorder, _RequestRecorder) and recorder.request is not None
        request, backend = recorder.request, recorder.inner
        previous, iterations = start, 1
        rate = float(np.abs(wrenches - previous).max()) / self.dt
        while rate >= self.jerk_rate_tol and iterations < self.jerk_max_iterations:
            decision = backend.choose(request._replace(measured=wrenches))
            previous, wrenches = wrenches, decision.wrenches
            status, iterations = decision.status, iterations + 1
            rate = float(np.abs(wrenches - previous).max()) / self.dt
        converged = rate < self.jerk_rate_tol
        if not converged:
            status = f"not converged after {iterations} iterations ({status})"
        return StaticSample(wrenches, status, iterations, converged, rate)

    def row(
        self, label: str, point: LeanPoint, sample: StaticSample, request: WrenchRequest
    ) -> dict[str, object]:
        """One table row (without eta)."""
        f = sample.wrenches
        target = request.momentum.wrench
        row: dict[str, object] = {"backend": label, "xi": point.xi, "com_y": point.com[1]}
        margins = []
        for k, (foot, suffix) in enumerate(FEET):
            wrench = f[6 * k : 6 * k + 6]
            cone = self.contacts[foot]
            cop = cone.cop(wrench)
            row[f"fz_{suffix}"] = wrench[2] / self.weight
            row[f"cop_{suffix}_x"], row[f"cop_{suffix}_y"] = float(cop[0]), float(cop[1])
            margins.append(float(cone.margins(wrench).worst()))
        row["tau_norm"] = float(np.linalg.norm(request.torques.torques(f)))
        row["balance_residual"] = (
            float(np.abs(request.contacts.momentum_map @ f - target).max()) / self.weight
        )
        row["k_margin"] = min(margins)
        row["status"] = sample.status
        row["iterations"] = sample.iterations
        row["converged"] = sample.converged
        row["wrench_rate"] = sample.wrench_rate
        return row


def _xi_values(xi: Sequence[float] | np.ndarray | None) -> np.ndarray:
    if xi is None:
        return xi_grid()
    try:
        values = np.asarray(xi, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"xi must be a sequence of real numbers (rad), got {xi!r}") from None
    if values.ndim != 1 or values.size < 3:
        raise ConfigError(f"xi must be a 1-D grid of at least 3 values (rad), got {xi!r}")
    if not np.isfinite(values).all():
        raise ConfigError(f"xi must be finite (rad), got {values}")
    if not np.all(np.diff(values) > 0.0):
        raise ConfigError("xi must be strictly increasing")
    return values


def _evaluator(
    robot: str | Path | Robot,
    backends: Sequence[str],
    reference_criteria: Sequence[str],
    contacts: Mapping[str, RectangularContact] | None,
    backend_options: Mapping[str, Mapping[str, Any]] | None,
    dt: float,
    jerk_rate_tol: float,
    jerk_max_iterations: int,
) -> _Evaluator:
    if isinstance(backends, str) or isinstance(reference_criteria, str):
        raise ConfigError("backends and reference_criteria must be sequences of names")
    return _Evaluator(
        _load(robot),
        backends,
        reference_criteria,
        contacts,
        backend_options,
        dt,
        jerk_rate_tol,
        jerk_max_iterations,
    )


def icub_backend_sensitivity(
    robot: str | Path | Robot = "iCubGazeboV2_5",
    backends: Sequence[str] = BACKENDS,
    xi: Sequence[float] | np.ndarray | None = None,
    *,
    reference_criteria: Sequence[str] = REFERENCE_CRITERIA,
    eta_step: float | None = ETA_STEP,
    contacts: Mapping[str, RectangularContact] | None = None,
    backend_options: Mapping[str, Mapping[str, Any]] | None = None,
    dt: float = DT,
    jerk_rate_tol: float = JERK_RATE_TOL,
    jerk_max_iterations: int = JERK_MAX_ITERATIONS,
) -> pd.DataFrame:
    """Static CoPs and their sensitivity along ``chi`` for every backend and reference criterion.

    Args:
        robot: Robot config name, YAML path or loaded :class:`~wbc.robot.Robot`.
        backends: Backend names of :func:`wbc.backends.make_backend`.
        xi: Strictly increasing grid of the minimal coordinate (left hip roll minus home), rad,
            at least 3 values; :func:`xi_grid` (31 values in [-0.15, 0.15]) when None.
        reference_criteria: Subset of :data:`REFERENCE_CRITERIA` computed directly.
        eta_step: ``h`` of the central differences ``(CoP_y(xi + h) - CoP_y(xi - h)) / 2h``
            giving ``eta`` at each grid point, rad (two more equilibria per point; exact
            except within ``h`` of a change of the active cone constraints); None: second-order
            differences of the grid values (:func:`numpy.gradient`), which average across such
            changes.
        contacts: The controllers' set K of each foot; the paper's coefficients (mu 1/3,
            mu_z 1/75, fz_min 10 N) on the config's sole rectangles when None.
        backend_options: Options per backend, over :data:`DEFAULT_BACKEND_OPTIONS`
            (qp: daqp, socp: clarabel).
        dt: Control period, s (the jerk integrates with it).
        jerk_rate_tol: Convergence threshold of the jerk iteration, N/s.
        jerk_max_iterations: Cap on the jerk iterations per equilibrium.

    Returns:
        One row per (criterion, xi), columns :data:`COLUMNS`: ``backend`` (backend or reference
        criterion name), ``xi`` (rad), ``com_y`` (world CoM y, m), ``fz_L``, ``fz_R`` (divided
        by m g), ``cop_*_x``, ``cop_*_y`` (sole frame, m), ``eta_L``, ``eta_R`` (d CoP_y / d xi,
        m/rad), ``tau_norm`` (``||tau||`` of the eq. 23 map, N m), ``balance_residual``
        (``max |A f - b| / (m g)``), ``k_margin`` (smallest margin of ``f`` to the exact K of
        either foot, N or N m, < 0 outside), ``status``, ``iterations``, ``converged`` and
        ``wrench_rate`` (see :class:`StaticSample`).

    Raises:
        BackendNotFoundError: A backend name is unknown (the registry's error).
        ConfigError: (a ValueError) Invalid grid or options, or an ``xi`` where the soles
            cannot both stay flat, a joint leaves its limits or the CoM leaves the support
            polygon (the message names that ``xi``).
    """
    values = _xi_values(xi)
    step = None if eta_step is None else _step(eta_step)
    evaluator = _evaluator(
        robot,
        backends,
        reference_criteria,
        contacts,
        backend_options,
        dt,
        jerk_rate_tol,
        jerk_max_iterations,
    )
    points, start = [], None
    for value in values:  # validate the whole path before any controller runs
        points.append(evaluator.path.solve(float(value), start))
        start = points[-1].q
        if step is not None:
            for side in (value - step, value + step):
                evaluator.path.solve(float(side), start)
    rows: dict[str, list[dict[str, object]]] = {label: [] for label in evaluator.labels()}
    for point in points:
        centre = evaluator.evaluate(point)
        eta = {} if step is None else evaluator.eta(point, centre, step)
        for label, (sample, request) in centre.items():
            row = evaluator.row(label, point, sample, request)
            if step is not None:
                row["eta_L"], row["eta_R"] = (float(v) for v in eta[label])
            rows[label].append(row)
    tables = []
    for label_rows in rows.values():
        table = pd.DataFrame(label_rows)
        if step is None:
            for _, suffix in FEET:
                table[f"eta_{suffix}"] = np.gradient(
                    table[f"cop_{suffix}_y"].to_numpy(), values, edge_order=2
                )
        tables.append(table)
    return pd.concat(tables, ignore_index=True)[list(COLUMNS)]


def _step(step: float) -> float:
    if isinstance(step, bool) or not (
        isinstance(step, int | float) and math.isfinite(step) and step > 0.0
    ):
        raise ConfigError(
            f"the finite-difference step must be a positive number (rad), got {step!r}"
        )
    return float(step)


def local_sensitivity(
    robot: str | Path | Robot,
    criterion: str,
    xi: float,
    step: float = ETA_STEP,
    **options: Any,
) -> tuple[float, float]:
    """``(eta_L, eta_R)`` at one ``xi`` by central differences with step ``step``.

    ``(CoP_y(xi + h) - CoP_y(xi - h)) / 2h``, the jerk starting at ``xi +- h`` from its
    converged wrench at ``xi``, exactly as :func:`icub_backend_sensitivity` does on its grid.

    Args:
        robot: As in :func:`icub_backend_sensitivity`.
        criterion: A backend name or a name of :data:`REFERENCE_CRITERIA`.
        xi: Where, rad.
        step: ``h``, rad, > 0.
        **options: ``contacts``, ``backend_options``, ``dt``, ``jerk_rate_tol``,
            ``jerk_max_iterations`` as in :func:`icub_backend_sensitivity`.

    Returns:
        The two sensitivities, m/rad.

    Raises:
        BackendNotFoundError: ``criterion`` is neither a backend nor a reference criterion.
        ConfigError: As :func:`icub_backend_sensitivity`, an unknown option, or a bad step.
    """
    step = _step(step)
    reference = criterion in REFERENCE_CRITERIA
    known = {"contacts", "backend_options", "dt", "jerk_rate_tol", "jerk_max_iterations"}
    if set(options) - known:
        raise ConfigError(f"unknown options {sorted(set(options) - known)}")
    evaluator = _evaluator(
        robot,
        () if reference else (criterion,),
        (criterion,) if reference else (),
        options.get("contacts"),
        options.get("backend_options"),
        options.get("dt", DT),
        options.get("jerk_rate_tol", JERK_RATE_TOL),
        options.get("jerk_max_iterations", JERK_MAX_ITERATIONS),
    )
    point = evaluator.path.solve(_finite_xi(xi))
    eta = evaluator.eta(point, evaluator.evaluate(point), step)[criterion]
    return float(eta[0]), float(eta[1])


def summary(table: pd.DataFrame) -> pd.DataFrame:
    """Per criterion: the largest sensitivities and what bounds them.

    Args:
        table: Output of :func:`icub_backend_sensitivity`.

    Returns:
        One row per criterion (table order), columns :data:`SUMMARY_COLUMNS`:
        ``max_abs_eta_L``, ``max_abs_eta_R`` (m/rad), ``mean_abs_eta`` (mean of ``|eta|`` over
        both feet and the grid, m/rad), ``min_fz`` (smallest ``f_z / (m g)`` of either foot),
        ``max_abs_cop_y`` (m), ``min_k_margin`` (N or N m, < 0: outside K somewhere),
        ``all_converged`` and ``max_iterations``.

    Raises:
        ConfigError: ``table`` lacks a column of :data:`COLUMNS`.
    """
    missing = [c for c in COLUMNS if c not in table.columns]
    if missing:
        raise ConfigError(f"not a table of icub_backend_sensitivity: missing columns {missing}")
    rows = []
    for label, group in table.groupby("backend", sort=False):
        eta = np.abs(group[["eta_L", "eta_R"]].to_numpy(dtype=float))
        rows.append(
            {
                "backend": label,
                "max_abs_eta_L": float(eta[:, 0].max()),
                "max_abs_eta_R": float(eta[:, 1].max()),
                "mean_abs_eta": float(eta.mean()),
                "min_fz": float(group[["fz_L", "fz_R"]].to_numpy().min()),
                "max_abs_cop_y": float(np.abs(group[["cop_L_y", "cop_R_y"]].to_numpy()).max()),
                "min_k_margin": float(group["k_margin"].min()),
                "all_converged": bool(group["converged"].all()),
                "max_iterations": int(group["iterations"].max()),
            }
        )
    return pd.DataFrame(rows, columns=list(SUMMARY_COLUMNS))


def cone_activity(table: pd.DataFrame, tol: float = 1e-6) -> pd.DataFrame:
    """Where each criterion's wrench is on (or outside) the boundary of K, and how far each
    backend is from ``min_joint_torque`` where that wrench lies inside K.

    Args:
        table: Output of :func:`icub_backend_sensitivity`.
        tol: ``k_margin`` below which K counts as active, N or N m.

    Returns:
        One row per criterion: ``backend``, ``xi_at_or_outside_K`` (the grid ``xi`` with
        ``k_margin <= tol``, as text), ``max_diff_cop_y`` and ``max_diff_fz`` (largest
        difference from ``min_joint_torque`` where ``min_joint_torque`` is inside K by more than
        ``tol``, m and f_z / (m g); NaN without that reference).

    Raises:
        ConfigError: ``table`` lacks a column of :data:`COLUMNS`.
    """
    missing = [c for c in COLUMNS if c not in table.columns]
    if missing:
        raise ConfigError(f"not a table of icub_backend_sensitivity: missing columns {missing}")
    reference = table[table["backend"] == "min_joint_torque"].set_index("xi")
    interior = reference.index[reference["k_margin"] > tol]
    rows = []
    for label, group in table.groupby("backend", sort=False):
        active = group.loc[group["k_margin"] <= tol, "xi"].to_numpy()
        row: dict[str, object] = {
            "backend": label,
            "xi_at_or_outside_K": _ranges(group["xi"].to_numpy(), active) or "none",
        }
        chosen = group.set_index("xi").reindex(interior)
        for column, name in (("cop", "max_diff_cop_y"), ("fz", "max_diff_fz")):
            columns = [f"{column}_L_y", f"{column}_R_y"] if column == "cop" else ["fz_L", "fz_R"]
            diff = (chosen[columns] - reference.loc[interior, columns]).abs().to_numpy()
            row[name] = float(np.max(diff)) if diff.size else math.nan
        rows.append(row)
    return pd.DataFrame(rows)


def _ranges(grid: np.ndarray, chosen: np.ndarray) -> str:
    """``"[a, b], [c, d]"``: the runs of consecutive grid values that are in ``chosen``."""
    mask = np.isin(grid, chosen)
    runs, start = [], None
    for k, flag in enumerate(mask):
        if flag and start is None:
            start = k
        if start is not None and (not flag or k == len(mask) - 1):
            end = k if flag else k - 1
            runs.append(f"[{grid[start]:.3f}, {grid[end]:.3f}]")
            start = None
    return ", ".join(runs)


def write_compare_table(directory: Path, table: pd.DataFrame) -> Path:
    """Write :func:`summary` of ``table`` as ``directory / "sensitivity.csv"``.

    The comparison report (:func:`wbc.report.compare.write_compare_report`) shows that file, when
    present in a comparison directory, as its section "CoP sensitivity per backend".

    Returns:
        The path written.
    """
    from wbc.report.html import write_atomic

    path = Path(directory) / "sensitivity.csv"
    return write_atomic(path, summary(table).to_csv(index=False))


# ---------------------------------------------------------------------------- figure
_STYLES: Mapping[str, Mapping[str, object]] = {
    "qp": {"color": "tab:blue", "ls": "-", "lw": 2.2},
    "socp": {"color": "tab:orange", "ls": "--", "lw": 1.6},
    "jerk": {"color": "tab:green", "ls": "none", "marker": "o", "ms": 3.0},
    "min_wrench_norm": {"color": "black", "ls": "-", "lw": 1.0},
    "min_joint_torque": {"color": "tab:red", "ls": "-.", "lw": 1.2},
}


def figure_backend_cop(
    table: pd.DataFrame, contacts: Mapping[str, RectangularContact] | None = None
) -> Figure:
    """CoP_y of the left foot, f_z of the left foot and eta of both feet vs xi, every criterion.

    Args:
        table: Output of :func:`icub_backend_sensitivity`.
        contacts: When given, the left rectangle's y limits are drawn on the CoP panel.

    Returns:
        A 2 x 2 figure (left CoP_y, left f_z / (m g); eta_L, eta_R).
    """
    fig = Figure(figsize=(10.0, 7.0), layout="constrained")
    axes = fig.subplots(2, 2, squeeze=False)
    panels = (
        (axes[0][0], "cop_L_y", "CoP_y,L [m]"),
        (axes[0][1], "fz_L", "f_z,L / (m g)"),
        (axes[1][0], "eta_L", "eta_L = d CoP_y,L / d xi [m/rad]"),
        (axes[1][1], "eta_R", "eta_R = d CoP_y,R / d xi [m/rad]"),
    )
    for label, group in table.groupby("backend", sort=False):
        style = {"label": label, **_STYLES.get(str(label), {"lw": 1.0})}
        for ax, column, _ in panels:
            ax.plot(group["xi"], group[column], **style)
    if contacts is not None and "left" in contacts:
        for bound in contacts["left"].y:
            axes[0][0].axhline(bound, color="gray", ls=":", lw=1.0)
    for ax, _, ylabel in panels:
        ax.set_xlabel("xi = left hip roll [rad]")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize="small")
    return fig
