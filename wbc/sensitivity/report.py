"""The four-bar CoP-sensitivity study: ``fourbar.csv``, figures and ``index.html``.

:func:`sweep` evaluates the numeric pinocchio pipeline (:mod:`wbc.sensitivity.fourbar`) and the
sympy closed forms (:mod:`wbc.sensitivity.closed_form`) on a grid of ``xi`` for several
linkages; :func:`run_sensitivity` writes the results. Vertical forces and CoPs in the CSV come
from the numeric pipeline, the sensitivities ``eta`` from the derived closed forms; the report
shows how far the two (and finite differences of the numeric CoP) are apart.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Literal, NamedTuple

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from wbc.contacts import RectangularContact
from wbc.exceptions import ConfigError
from wbc.outputs import OutputDirectory, write_atomic
from wbc.progress import Progress
from wbc.report.html import HtmlReport, collect_run_header
from wbc.robot.config import load_robot_config
from wbc.sensitivity import closed_form, icub
from wbc.sensitivity.fourbar import (
    GRAVITY,
    Criterion,
    FourBar,
    build_fourbar,
    check_angle,
    configuration,
    evaluate,
    lemma3_check,
    point_force_wrench,
    sensitivity_fd,
    static_terms,
)

#: Linkages ``(l, d)`` in m: the paper's proportions, the same scaled by 2 (shows that the
#: minimum-norm criterion depends on the length unit), and a wider rod.
LINKAGES: tuple[tuple[float, float], ...] = ((0.5, 0.2), (1.0, 0.4), (0.5, 0.5))
#: Sampled range of the minimal coordinate, rad.
XI_RANGE: tuple[float, float] = (0.6, np.pi - 0.6)
#: Number of samples of ``xi`` per linkage and criterion.
N_XI = 101
#: Columns of ``fourbar.csv``, in order.
CSV_COLUMNS = ("criterion", "l", "d", "xi", "fz_L", "fz_R", "cop_L", "cop_R", "eta_L", "eta_R")
#: Finite-difference step used to cross-check ``eta``, rad.
FD_STEP = 1e-5
_STYLES = {
    Criterion.MIN_WRENCH_NORM: {"color": "tab:blue", "ls": "-", "label": "1) min wrench norm"},
    Criterion.MIN_JOINT_TORQUE: {"color": "tab:red", "ls": "--", "label": "2) min joint torque"},
    Criterion.MIN_TANGENTIAL: {"color": "tab:green", "ls": ":", "label": "min tangential"},
}
#: Vertical force / (m g) under which a foot's CoP is neither plotted nor used in the agreement
#: check (it diverges at f_z = 0).
_FZ_MIN = 0.05


class Sweep(NamedTuple):
    """Results of :func:`sweep`.

    Attributes:
        table: The rows of ``fourbar.csv`` (columns :data:`CSV_COLUMNS`).
        agreement: Per criterion and linkage, the largest discrepancies between the numeric
            pipeline and the closed forms and the largest balance residuals.
        lemma3: Per linkage, the numerical Lemma 3 check over the grid.
        finite_differences: ``criterion, l, d, xi, eta_L, eta_R``: central differences of the
            numeric CoPs, m/rad.
    """

    table: pd.DataFrame
    agreement: pd.DataFrame
    lemma3: pd.DataFrame
    finite_differences: pd.DataFrame


def xi_grid(xi_range: tuple[float, float] = XI_RANGE, n: int = N_XI) -> np.ndarray:
    """``n`` evenly spaced ``xi`` in ``xi_range`` (rad), validated.

    Raises:
        ConfigError: The range leaves ``(0, pi)``, is empty, or ``n < 2``.
    """
    low, high = (check_angle(v) for v in xi_range)
    if low >= high:
        raise ConfigError(f"xi range must be increasing, got {xi_range!r}")
    if int(n) != n or n < 2:
        raise ConfigError(f"the number of xi samples must be an integer >= 2, got {n!r}")
    return np.linspace(low, high, int(n))


def _mixed_error(a: np.ndarray, b: np.ndarray, where: np.ndarray | None = None) -> float:
    """``max |a - b| / max(1, |b|)`` (absolute for small values, relative for large ones).

    Args:
        a: Values, any shape.
        b: Reference values, same shape.
        where: Optional boolean mask of the entries to compare, same shape.
    """
    error = np.abs(a - b) / np.maximum(1.0, np.abs(b))
    return float(np.max(error if where is None else error[where], initial=0.0))


def _criterion_results(
    fourbar: FourBar, criterion: Criterion, xi: np.ndarray
) -> tuple[pd.DataFrame, pd.DataFrame, dict[str, object]]:
    """CSV rows, finite differences and agreement row of one criterion on one linkage."""
    leg, rod = fourbar.leg_length, fourbar.rod_length
    weight = fourbar.mass * GRAVITY
    samples = [evaluate(fourbar, v, criterion) for v in xi]
    fz = np.array([s.fz for s in samples]).T
    cop = np.array([s.cop for s in samples]).T
    fd = np.array([sensitivity_fd(fourbar, v, criterion, FD_STEP) for v in xi]).T
    exact = closed_form.evaluate(criterion, leg, rod, xi)
    loaded = np.abs(fz) >= _FZ_MIN
    key = {"criterion": criterion.value, "l": leg, "d": rod}
    rows = pd.DataFrame(
        {
            **key,
            "xi": xi,
            "fz_L": fz[0],
            "fz_R": fz[1],
            "cop_L": cop[0],
            "cop_R": cop[1],
            "eta_L": exact.eta[0],
            "eta_R": exact.eta[1],
        }
    )
    differences = pd.DataFrame({**key, "xi": xi, "eta_L": fd[0], "eta_R": fd[1]})
    agreement: dict[str, object] = {
        **key,
        "fz numeric vs closed form": _mixed_error(fz, exact.fz),
        "CoP numeric vs closed form": _mixed_error(cop, exact.cop, loaded),
        "eta FD vs closed form": _mixed_error(fd, exact.eta, loaded),
        "static residual / (m g)": max(s.solution.static_residual for s in samples) / weight,
        "centroidal residual / (m g)": max(s.solution.centroidal_residual for s in samples)
        / weight,
    }
    return rows, differences, agreement


def _lemma3_row(fourbar: FourBar, xi: np.ndarray) -> dict[str, object]:
    """The numerical Lemma 3 check of one linkage over ``xi``, as a table row."""
    weight = fourbar.mass * GRAVITY
    checks = [lemma3_check(static_terms(fourbar, configuration(fourbar, v))) for v in xi]
    printed = closed_form.PRINTED_LEMMA3_MATRIX
    return {
        "l": fourbar.leg_length,
        "d": fourbar.rod_length,
        "max |f_tangential - f_min_norm| / (m g)": max(c.max_difference for c in checks) / weight,
        "max |f_y| of min-norm / (m g)": max(c.tangential_of_min_norm for c in checks) / weight,
        "dim of min-tangential set without tie-break": ", ".join(
            str(n) for n in sorted({c.minimiser_dimension for c in checks})
        ),
        "max |[e1 e4]^T N_f - printed|": max(
            float(np.max(np.abs(c.reduced_matrix - printed))) for c in checks
        ),
    }


def sweep(
    linkages: Sequence[tuple[float, float]] = LINKAGES,
    xi: np.ndarray | None = None,
) -> Sweep:
    """Evaluate every criterion on every linkage over ``xi`` (default :func:`xi_grid`).

    Args:
        linkages: ``(l, d)`` pairs, m.
        xi: Minimal coordinates, rad, shape (n,), n >= 1, each at least :data:`FD_STEP` away
            from 0 and pi.

    Raises:
        ConfigError: A length is not positive or an ``xi`` is out of range.
    """
    xi = xi_grid() if xi is None else np.array([check_angle(v) for v in np.ravel(xi)])
    if xi.size == 0 or xi.min() - FD_STEP <= 0.0 or xi.max() + FD_STEP >= np.pi:
        raise ConfigError(f"give at least one xi, {FD_STEP} rad away from 0 and pi")
    rows, differences, agreement, lemma3 = [], [], [], []
    for leg, rod in linkages:
        fourbar = build_fourbar(leg, rod)
        for criterion in Criterion:
            table, fd, row = _criterion_results(fourbar, criterion, xi)
            rows.append(table)
            differences.append(fd)
            agreement.append(row)
        lemma3.append(_lemma3_row(fourbar, xi))
    return Sweep(
        table=pd.concat(rows, ignore_index=True)[list(CSV_COLUMNS)],
        agreement=pd.DataFrame(agreement),
        lemma3=pd.DataFrame(lemma3),
        finite_differences=pd.concat(differences, ignore_index=True),
    )


def _select(table: pd.DataFrame, criterion: Criterion, leg: float, rod: float) -> pd.DataFrame:
    chosen = (table["criterion"] == criterion.value) & (table["l"] == leg) & (table["d"] == rod)
    return table[chosen]


def _linkages(table: pd.DataFrame) -> list[tuple[float, float]]:
    return list(dict.fromkeys(zip(table["l"], table["d"], strict=True)))


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``(first, last)`` indices of the runs of True in ``mask``."""
    runs, start = [], None
    for i, flag in enumerate(mask):
        if flag and start is None:
            start = i
        if start is not None and (not flag or i == len(mask) - 1):
            runs.append((start, i if flag else i - 1))
            start = None
    return runs


def _panels(count: int, rows: int = 1) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=(4.3 * count, 3.3 * rows), layout="constrained")
    return fig, fig.subplots(rows, count, squeeze=False)


def _shade_pulling(ax: Axes, table: pd.DataFrame, leg: float, rod: float, foot: str) -> None:
    """Shade the xi where some criterion needs a negative vertical force on ``foot``."""
    for criterion in Criterion:
        rows = _select(table, criterion, leg, rod)
        xi = rows["xi"].to_numpy()
        for first, last in _runs(rows[f"fz_{foot}"].to_numpy() <= 0.0):
            ax.axvspan(xi[first], xi[last], color=_STYLES[criterion]["color"], alpha=0.1, lw=0)


def figure_vertical_force(table: pd.DataFrame, foot: str = "R") -> Figure:
    """Vertical force / (m g) of one foot vs xi, all criteria, one panel per linkage (Fig. S.3)."""
    linkages = _linkages(table)
    fig, axes = _panels(len(linkages))
    for ax, (leg, rod) in zip(axes[0], linkages, strict=True):
        for criterion in Criterion:
            rows = _select(table, criterion, leg, rod)
            ax.plot(rows["xi"], rows[f"fz_{foot}"], **_STYLES[criterion])
        ax.axhline(0.0, color="black", lw=0.6)
        ax.set_title(f"l = {leg:g} m, d = {rod:g} m")
        ax.set_xlabel("xi [rad]")
        ax.set_ylabel(f"f_z,{foot} / (m g)")
    axes[0][0].legend(fontsize="small")
    return fig


def _masked(rows: pd.DataFrame, column: str, foot: str) -> np.ndarray:
    values = rows[column].to_numpy(dtype=float).copy()
    values[rows[f"fz_{foot}"].to_numpy() < _FZ_MIN] = np.nan
    return values


def figure_cop(table: pd.DataFrame, foot: str = "L") -> Figure:
    """Static CoP of one foot vs xi, all criteria, one panel per linkage (Fig. S.4a)."""
    linkages = _linkages(table)
    fig, axes = _panels(len(linkages))
    for ax, (leg, rod) in zip(axes[0], linkages, strict=True):
        _shade_pulling(ax, table, leg, rod, foot)
        for criterion in Criterion:
            rows = _select(table, criterion, leg, rod)
            ax.plot(rows["xi"], _masked(rows, f"cop_{foot}", foot), **_STYLES[criterion])
        ax.set_title(f"l = {leg:g} m, d = {rod:g} m")
        ax.set_xlabel("xi [rad]")
        ax.set_ylabel(f"CoP_{foot} [m]")
    axes[0][0].legend(fontsize="small")
    return fig


def figure_sensitivity(table: pd.DataFrame, differences: pd.DataFrame) -> Figure:
    """eta of both feet vs xi: closed forms (lines) and finite differences (markers)."""
    linkages = _linkages(table)
    fig, axes = _panels(len(linkages), rows=2)
    for row, foot in enumerate(("L", "R")):
        for ax, (leg, rod) in zip(axes[row], linkages, strict=True):
            _shade_pulling(ax, table, leg, rod, foot)
            for criterion in Criterion:
                rows = _select(table, criterion, leg, rod)
                fd = _select(differences, criterion, leg, rod)
                style = _STYLES[criterion]
                ax.plot(rows["xi"], _masked(rows, f"eta_{foot}", foot), **style)
                fd_values = fd[f"eta_{foot}"].to_numpy(dtype=float).copy()
                fd_values[rows[f"fz_{foot}"].to_numpy() < _FZ_MIN] = np.nan
                ax.plot(fd["xi"][::5], fd_values[::5], "o", ms=2.5, color=style["color"])
            ax.set_title(f"l = {leg:g} m, d = {rod:g} m")
            ax.set_xlabel("xi [rad]")
            ax.set_ylabel(f"eta_{foot} [m/rad]")
    axes[0][0].legend(fontsize="small")
    return fig


def _pulling_table(table: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for leg, rod in _linkages(table):
        for criterion in Criterion:
            chosen = _select(table, criterion, leg, rod)
            xi = chosen["xi"].to_numpy()
            for foot in ("L", "R"):
                fz = chosen[f"fz_{foot}"].to_numpy()
                runs = _runs(fz <= 0.0)
                rows.append(
                    {
                        "criterion": criterion.value,
                        "l": leg,
                        "d": rod,
                        "foot": foot,
                        "min f_z / (m g)": float(fz.min()),
                        "xi with f_z <= 0 (grid)": ", ".join(
                            f"[{xi[a]:.3f}, {xi[b]:.3f}]" for a, b in runs
                        )
                        or "none",
                    }
                )
    return pd.DataFrame(rows)


def add_backend_section(
    report: HtmlReport,
    backend_table: pd.DataFrame | None = None,
    contacts: Mapping[str, RectangularContact] | None = None,
) -> dict[str, bytes]:
    """Section for the per-backend iCub CoP-sensitivity table.

    Args:
        report: The report to extend.
        backend_table: The table of :func:`wbc.sensitivity.icub.icub_backend_sensitivity`
            (summary, cone activity, excerpt and a figure are shown), any other DataFrame
            (shown as is), or ``None``, which states that the table was not computed in this
            run (nothing is invented).
        contacts: The set K the table was computed with (its rectangles are drawn);
            :func:`wbc.sensitivity.icub.default_contacts` of iCubGazeboV2_5 when None.

    Returns:
        The section's figures as SVG documents by file name (empty unless ``backend_table``
        is a full iCub table).

    Raises:
        TypeError: ``backend_table`` is neither ``None`` nor a DataFrame.
    """
    report.section("iCub: CoP sensitivity per backend")
    if backend_table is None:
        report.paragraph(
            "Not computed in this run: the per-backend CoP-sensitivity table of the iCub "
            "comparison was not provided, so no values are shown here."
        )
        return {}
    if not isinstance(backend_table, pd.DataFrame):
        raise TypeError(f"backend_table must be a pandas DataFrame or None, got {backend_table!r}")
    if not set(icub.COLUMNS) <= set(backend_table.columns):
        report.table(backend_table, caption="CoP sensitivity of the iCub, per controller backend.")
        return {}
    table = backend_table
    xi = np.sort(table["xi"].unique())
    report.paragraph(
        "Path: static two-feet equilibria chi(xi) of the iCub (iCubGazeboV2_5). Both soles stay "
        "exactly at their standing poses (flat, level, on the ground); the pelvis keeps its "
        "orientation, height and forward position and moves sideways; arms, torso and neck "
        "keep the home posture. The minimal coordinate xi is the left hip roll minus its home "
        "value (rad), as in Sect. G of the supplementary material (the four-bar's q1); the "
        "other 11 leg joints and the lateral base position follow from the closed chain "
        f"(Newton). Sampled: {len(xi)} values of xi in [{xi[0]:.3f}, {xi[-1]:.3f}] rad; the "
        f"CoM y moves over [{table['com_y'].min():.4f}, {table['com_y'].max():.4f}] m "
        "(xi > 0 moves it towards the right foot, -y)."
    )
    report.paragraph(
        "Wrenches at v = 0 with references holding the current CoM and posture (H_dot* = 0, "
        "target m g e3): qp (daqp) and socp (clarabel) after one Controller.step; jerk after "
        "iterating its law on the Controller's request with measured = the previous f*, from "
        "the minimum-norm wrench, until max |f_k - f_(k-1)| / dt < "
        f"{icub.JERK_RATE_TOL:g} N/s (dt = {icub.DT:g} s, cap {icub.JERK_MAX_ITERATIONS}); "
        "min_wrench_norm: f = A^+ m g e3; min_joint_torque: minimum ||tau|| of the eq. 23 "
        "torque map over the balancing wrenches, without cones. Per foot: f_z / (m g), CoP in "
        "the sole frame (CoP_x = -M_y / f_z, CoP_y = M_x / f_z) and eta = d CoP_y / d xi "
        "(m/rad), by central differences with a small step. The table is icub_backends.csv."
    )
    report.table(
        icub.summary(table),
        caption="Per criterion: largest and mean |eta| (m/rad) over the path, smallest "
        "f_z / (m g), largest |CoP_y| (m), smallest margin to K (N or N m, < 0: outside K), "
        "convergence and the largest number of iterations (jerk: law iterations).",
        float_format="{:.4g}",
    )
    svgs = {
        "icub_cop.svg": report.figure(
            icub.figure_backend_cop(
                table, contacts or icub.default_contacts(load_robot_config("iCubGazeboV2_5"))
            ),
            "iCub along chi(xi): left-foot CoP_y (dotted: edges of the contact rectangle), "
            "left-foot f_z / (m g), and eta of both feet, for every backend and reference "
            "criterion. qp, socp and jerk lie on top of each other.",
        )
    }
    report.table(
        icub.cone_activity(table),
        caption="Grid xi where a criterion's wrench is on the boundary of K (backends) or "
        "outside it (references, which ignore K), and the largest difference from "
        "min_joint_torque where that wrench is inside K.",
        float_format="{:.3g}",
    )
    report.paragraph(_backend_findings(table))
    every = max(1, (len(xi) - 1) // 6)
    excerpt = table[table["xi"].isin(xi[::every])]
    report.table(
        excerpt[
            [
                "backend",
                "xi",
                "fz_L",
                "fz_R",
                "cop_L_y",
                "cop_R_y",
                "eta_L",
                "eta_R",
                "k_margin",
                "iterations",
            ]
        ],
        caption="Excerpt of icub_backends.csv (every few samples).",
        float_format="{:.4g}",
    )
    return svgs


def _backend_findings(table: pd.DataFrame) -> str:
    """A few sentences computed from the table (no number is written by hand)."""
    parts = []
    xi = np.sort(table["xi"].unique())
    centre = xi[np.argmin(np.abs(xi))]
    at_centre = table[table["xi"] == centre].set_index("backend")
    etas = ", ".join(
        f"{name} {row['eta_L']:.3f}/{row['eta_R']:.3f}" for name, row in at_centre.iterrows()
    )
    parts.append(f"eta_L/eta_R at xi = {centre:.3f} rad (m/rad): {etas}.")
    jerk = table[table["backend"] == "jerk"]
    if len(jerk):
        state = "all converged" if jerk["converged"].all() else "NOT all converged"
        parts.append(
            f"jerk: {state}, {int(jerk['iterations'].min())}-{int(jerk['iterations'].max())} "
            f"iterations ({jerk['iterations'].max() * icub.DT:.1f} s of controller time at "
            f"most), final rate up to {jerk['wrench_rate'].max():.2g} N/s."
        )
    residual = table.groupby("backend", sort=False)["balance_residual"].max()
    parts.append(
        "Largest balance residual max |A f - m g e3| / (m g): "
        + ", ".join(f"{name} {value:.1e}" for name, value in residual.items())
        + "."
    )
    return " ".join(parts)


def _summary(verdicts: pd.DataFrame) -> str:
    labels = verdicts["expression"].str.split(" - ").str[0]
    matching = ", ".join(labels[verdicts["matches"] == "yes"]) or "none"
    different = ", ".join(labels[verdicts["matches"] == "no"]) or "none"
    return f"Match the stated model: {matching}. Do not match: {different}."


def _model_section(report: HtmlReport) -> None:
    report.section("Model and conventions")
    report.paragraph(
        "Planar four-bar linkage (Fig. S.1, S.2) built as a pinocchio model: base by a prismatic "
        "y, a prismatic z and a revolute x joint at the centre of the upper rod (length d), two "
        "legs (length l) of a hip and an ankle revolute joint each. Point masses: m_l at "
        "mid-leg, m_b = 2 m_l at the rod centre, massless feet (Assumption 2). At q = chi(xi) "
        "(eq. S.4) the right foot is at the origin and the left foot at y = d, both foot frames "
        "are aligned with the world and the legs make the angle xi with the ground, measured "
        "from +y; the CoM is at y = d/2 + (3/4) l cos xi. The feet are rigid planar contacts "
        "(3 constraints each): 7 coordinates, 1 degree of freedom."
    )
    point = 0.03
    wrench = point_force_wrench(point, (2.0, 10.0))
    report.paragraph(
        "Contact wrenches: (f_y, f_z, M_x) per foot, exerted by the ground on the foot, in the "
        "foot frame, moment about the foot-frame origin; f = (f_L, f_R). Centre of pressure "
        "along the foot's y axis: CoP = M_x / f_z, the planar case of the project convention "
        "CoP_y = M_x / f_z. Check "
        f"with pinocchio's SE3 action: a point force (f_y, f_z) = (2, 10) N applied at y = "
        f"{point} m gives M_x = {wrench[2]:.4g} N m about the origin, so CoP = "
        f"{wrench[2] / wrench[1]:.4g} m: a positive moment about +x moves the CoP to +y."
    )
    report.paragraph(
        "Criteria: the wrenches satisfying the static balance G(q) = J^T f + B tau (eq. 4 at "
        "v = 0, equivalent to the centroidal balance X f = m g e_2 of eq. S.7) are a "
        "3-dimensional affine set. 1) min_wrench_norm minimises the Euclidean norm of f in SI "
        "units (moments weighted with L0 = 1 m, so the result depends on the length unit, "
        "as a linkage and its scaled copy show); 2) min_joint_torque minimises ||tau|| "
        "with tau = B^+ (G - J^T f), the torques of eq. S.23 at v = 0; min_tangential minimises "
        "f_y,L^2 + f_y,R^2. Ties are broken by the minimum norm of f."
    )
    report.paragraph(
        "Sensitivity: eta = d CoP / d xi in m/rad, Definition 2 with Z = d chi / d xi so that "
        "zeta = xi_dot. In fourbar.csv, fz_L and fz_R (divided by m g) and the CoPs come from "
        "the numeric pinocchio pipeline and eta from the closed forms derived with sympy; "
        f"central finite differences of the numeric CoPs (step {FD_STEP} rad) cross-check eta."
    )


def run_sensitivity(
    out_dir: Path,
    backend_table: pd.DataFrame | Literal["compute"] | None = "compute",
    linkages: Sequence[tuple[float, float]] = LINKAGES,
    n_xi: int = N_XI,
    progress: Progress | None = None,
) -> Path:
    """Run the four-bar and the iCub CoP-sensitivity studies and write their outputs.

    Writes ``fourbar.csv`` (one row per criterion, l, d and xi; columns :data:`CSV_COLUMNS`),
    ``closed_form_comparison.csv``, ``icub_backends.csv`` (the per-backend iCub table, when
    there is one) and ``icub_backends_summary.csv``, the figures as SVG files and, last,
    ``index.html``, into a staging directory swapped in at the end (the directory is replaced
    as a whole: :class:`wbc.outputs.OutputDirectory`).

    Args:
        out_dir: Output directory: new, empty or written by wbc (replaced as a whole).
        backend_table: ``"compute"`` (default): compute the per-backend iCub table with
            :func:`wbc.sensitivity.icub.icub_backend_sensitivity` (defaults: qp, socp, jerk and
            the two reference criteria, 31 xi in [-0.15, 0.15] rad; about 25 s); a DataFrame:
            use it as that table; ``None``: skip it (the report says it was not computed).
        linkages: ``(l, d)`` pairs, m.
        n_xi: Number of samples of xi in :data:`XI_RANGE`.
        progress: Told as each of the four steps starts (iCub table, four-bar sweep, closed
            forms, report).

    Returns:
        ``out_dir`` (the report is ``out_dir / "index.html"``).

    Raises:
        ConfigError: Invalid lengths or sample count (checked before anything is written).
        OutputError: ``out_dir`` is refused, locked or cannot be made (checked before any
            work), or cannot be written (it is then left as it was).
    """
    out_dir = Path(out_dir)
    if not linkages:
        raise ConfigError("at least one (l, d) linkage is needed")
    for leg, rod in linkages:
        build_fourbar(leg, rod)  # validates before any work
    xi = xi_grid(XI_RANGE, n_xi)
    if isinstance(backend_table, str) and backend_table != "compute":
        raise ConfigError(
            f"backend_table must be 'compute', a DataFrame or None, got {backend_table!r}"
        )
    output = OutputDirectory(out_dir, "sensitivity")  # fail early if it is refused
    with output:
        _write(output.path, backend_table, linkages, xi, progress)
    return out_dir


def _write(
    out_dir: Path,
    backend_table: pd.DataFrame | Literal["compute"] | None,
    linkages: Sequence[tuple[float, float]],
    xi: np.ndarray,
    progress: Progress | None,
) -> None:
    """Compute and write everything :func:`run_sensitivity` writes into ``out_dir``."""
    step = progress.start if progress is not None else lambda what: None
    step("the iCub's CoP sensitivity per backend")
    if isinstance(backend_table, str):
        backend_table = icub.icub_backend_sensitivity()
    step("the four-bar sweep")
    result = sweep(linkages, xi)
    step("the closed forms (sympy)")
    verdicts = closed_form.comparison_table()
    step("the report")

    report = HtmlReport("CoP sensitivity of the planar four-bar linkage", collect_run_header())
    _model_section(report)
    report.section("Vertical force and CoP")
    figures = {
        "fz_right.svg": (
            figure_vertical_force(result.table, "R"),
            "Like Fig. S.3: right-foot vertical force / (m g) vs xi. min_tangential coincides "
            "with min_wrench_norm (Lemma 3).",
        ),
        "cop_left.svg": (
            figure_cop(result.table, "L"),
            "Like Fig. S.4a: left-foot static CoP vs xi. Not drawn where f_z,L < "
            f"{_FZ_MIN} m g (the CoP diverges at f_z = 0); shaded: f_z,L <= 0 for the "
            "criterion of that colour (the ground would have to pull).",
        ),
        "eta.svg": (
            figure_sensitivity(result.table, result.finite_differences),
            "CoP sensitivity eta vs xi, left (top) and right (bottom) foot: closed forms "
            "(lines) and finite differences of the numeric pipeline (dots, every 5th sample).",
        ),
    }
    svgs = {}
    for name, (fig, caption) in figures.items():
        svgs[name] = report.figure(fig, caption)
    report.table(
        _pulling_table(result.table),
        caption="Where each criterion needs a non-positive vertical force (sampled grid).",
    )

    report.section("Closed forms: derivation vs the printed expressions")
    report.paragraph(
        "Each printed expression is transcribed and compared with the sympy derivation from "
        "Assumption 2 (general in m_b / m_l and in the moment weight L0, then m_b = 2 m_l, "
        "L0 = 1 m). Identity is tested by evaluation at pseudo-random points to 25 digits; the "
        "diagnostics (dimensional homogeneity, a mass ratio or a left/right swap reproducing "
        "the printed form, internal consistency) are computed."
    )
    report.paragraph(_summary(verdicts))
    report.table(verdicts)

    report.section("Lemma 3")
    report.paragraph(
        "Numerical check on the sampled grid: minimum tangential force (ties broken by minimum "
        "||f||) against minimum wrench norm, the tangential forces of the minimum-norm "
        "solution, the dimension of the set minimising the tangential forces alone, and the "
        "reduced equation of the proof against the printed 1/2 [1 0 0 -1 0 0; -1 0 0 1 0 0]."
    )
    report.table(result.lemma3, float_format="{:.3g}")

    report.section("Numeric pipeline vs closed forms")
    report.paragraph(
        "Largest discrepancy over the grid, max |a - b| / max(1, |b|) (b: closed form), and "
        "largest balance residuals of the numeric pipeline, divided by m g. CoP and eta are "
        f"compared where |f_z| >= {_FZ_MIN} m g on that foot: both diverge where f_z "
        "crosses zero, and so does the finite-difference error there."
    )
    report.table(result.agreement, float_format="{:.3g}")

    svgs.update(add_backend_section(report, backend_table))

    write_atomic(out_dir / "fourbar.csv", result.table.to_csv(index=False))
    if isinstance(backend_table, pd.DataFrame):
        write_atomic(out_dir / "icub_backends.csv", backend_table.to_csv(index=False))
        if set(icub.COLUMNS) <= set(backend_table.columns):
            summary = icub.summary(backend_table).to_csv(index=False)
            write_atomic(out_dir / "icub_backends_summary.csv", summary)
    write_atomic(out_dir / "closed_form_comparison.csv", verdicts.to_csv(index=False))
    for name, svg in svgs.items():
        write_atomic(out_dir / name, svg)
    report.write(out_dir / "index.html")
