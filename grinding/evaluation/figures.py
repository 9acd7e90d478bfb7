"""The paper's result figures (Mohy El Dine et al. 2018, Section 5, Figs. 3-11).

:func:`MakeFigures` turns the log of one simulated run into nine PNG files,
one per figure of the paper's experimental section. It uses the object API of
matplotlib (:class:`matplotlib.figure.Figure` with the Agg canvas), so it
touches no pyplot state and is safe to call from tests and scripts alike.

Log format: a mapping from name to numpy array; every time series is sampled
at the same N times. The required keys (:data:`LOG_KEYS`) are

- ``t`` (N,): sample times [s].
- ``r_d`` (N, 3): desired disc-centre position in the world frame W [m].
- ``r_d_dot`` (N, 3): desired disc-centre velocity in W [m/s].
- ``p`` (N, 3): actual disc-centre position in W [m].
- ``v`` (N, 3): actual disc-centre velocity in W [m/s].
- ``R_WP`` (3, 3): rotation of the wall frame P in W; its columns are Px, Py
  (in the wall plane: along the wall, up the wall) and Pz (the wall's outward
  normal).
- ``p_WP`` (3,): origin of the wall frame P in W [m].
- ``F_d`` (N,): desired normal force [N].
- ``F_filtered`` (N,): moving-average-filtered measured normal force [N].
- ``F_raw`` (N,): unfiltered measured normal force from the F/T sensor [N].
- ``F_contact`` (N,): ground-truth contact normal force [N].
- ``F_cmd`` (N,): force command of the force loop [N].
- ``S_f`` (N,): force-selection element along the wall normal, in [0, 1].
- ``S_v`` (N,): velocity-selection element along the wall normal, in [0, 1].
- ``ft_force_S`` (N, 3): F/T sensor force in the sensor frame S [N].
- ``ft_torque_S`` (N, 3): F/T sensor torque in the sensor frame S [N.m].
- ``tau_wrist`` (N, 2): measured/commanded torques on joints 5 and 6 [N.m].
- ``zmp_T`` (N, 2): centre of pressure of the tool-wall contact wrench in the
  tool frame T (x, y) [m]; NaN where there is no contact (or no ground truth).
- ``disc_radius`` (0-d): radius of the grinding disc [m].

Optional keys (:data:`OPTIONAL_LOG_KEYS`):

- ``tau_wrist_external`` (N, 2): external torques on joints 5 and 6 [N.m].
- ``zmp_ft_T`` (N, 2): the zero-moment point from the F/T wrench, as the
  paper computes it, in T [m].

Removal map keys (:data:`REMOVAL_LOG_KEYS`, grinding.evaluation.removal_map;
every run's log has them unless ``removal.enabled`` is false): with them,
:func:`MakeFigures` also writes :data:`REMOVAL_FIGURE`, Fig. 12 (ours): the
depth ground off the wall, the disc centre's path over it and the intended
region outlined.

- ``removal_depth_m`` (rows, columns): the depth of each cell [m].
- ``removal_region`` (rows, columns): the intended region's cells (bool).
- ``removal_origin_m`` (2,), ``removal_cell_m`` (): the grid's corner in the
  real wall's face frame G [m] and its cells' side [m].
- ``X_WG`` (4, 4): G's pose in W (the real wall's face, RealWallPose).
- ``removal_outside_m3`` (): the volume removed outside the grid [m^3].
- ``removal_estimated`` (): whether the map is estimated from the F/T
  wrench and the commanded path (a measured log) rather than simulated.

Positions, velocities and their errors are plotted in the wall frame P:
x (along wall), y (up the wall), z (wall normal). NaN samples are left out
(gaps in lines); a run without contact gives an empty ZMP plot.

The metrics mapping may hold the event times ``first_contact_time_s``,
``impact_time_s``, ``grinding_start_s`` and ``grinding_end_s`` [s]; finite
ones are drawn as dashed vertical lines on the time plots, missing or NaN ones
are skipped. Fig. 8 shades the metrics' windows (grinding.evaluation.metrics.
ComputeMetrics) from ``first_contact_time_s``, ``ramp_end_time_s`` and
``grinding_end_s``.
"""

from __future__ import annotations

import math
import pathlib
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from grinding.evaluation.metrics import EVENTS, EventsInOrder, InsideShare

__all__ = [
    "EVENT_KEYS",
    "FIGURE_FILES",
    "FORCE_ERROR_BOUND_N",
    "LOG_KEYS",
    "OPTIONAL_LOG_KEYS",
    "REMOVAL_FIGURE",
    "REMOVAL_LOG_KEYS",
    "MakeFigures",
    "RemovalFigure",
]

LOG_KEYS: tuple[str, ...] = (
    "t",
    "r_d",
    "r_d_dot",
    "p",
    "v",
    "R_WP",
    "p_WP",
    "F_d",
    "F_filtered",
    "F_raw",
    "F_contact",
    "F_cmd",
    "S_f",
    "S_v",
    "ft_force_S",
    "ft_torque_S",
    "tau_wrist",
    "zmp_T",
    "disc_radius",
)
"""Names of the log entries :func:`MakeFigures` requires, in checking order."""

OPTIONAL_LOG_KEYS: tuple[str, ...] = ("tau_wrist_external", "zmp_ft_T")
"""Names of the log entries :func:`MakeFigures` plots when present."""

FIGURE_FILES: tuple[str, ...] = (
    "fig03_position.png",
    "fig04_velocity.png",
    "fig05_position_error.png",
    "fig06_reaction_forces.png",
    "fig07_normal_force.png",
    "fig08_force_error.png",
    "fig09_selection.png",
    "fig10_wrist_torques.png",
    "fig11_zmp.png",
)
"""File names written by :func:`MakeFigures`, in the order returned."""

REMOVAL_FIGURE = "fig12_removal.png"
"""Fig. 12 (ours), written when the log has a removal map."""

REMOVAL_LOG_KEYS: tuple[str, ...] = ("removal_depth_m", "removal_region", "removal_origin_m",
                                     "removal_cell_m", "X_WG", "removal_outside_m3",
                                     "removal_estimated")
"""Names of a removal map's log entries (grinding.evaluation.removal_map.RemovalLog)."""

_EVENT_COLORS = {"impact_time_s": "tab:red", "first_contact_time_s": "tab:purple",
                 "felt_contact_time_s": "tab:pink", "ramp_start_time_s": "tab:brown",
                 "grinding_start_s": "tab:green", "grinding_end_s": "tab:olive"}
EVENT_KEYS: tuple[tuple[str, str, str], ...] = tuple(
    (key, label, _EVENT_COLORS[key]) for key, label in EVENTS)
"""(metric key, legend label, colour) of the events marked on time plots (the metrics'
EVENTS; drawn, and listed, in time order)."""

FORCE_ERROR_BOUND_N = 10.0
"""The paper's bound on the normal-force error during grinding [N] (Fig. 8)."""

_FIGSIZE_IN = (8.0, 5.0)
_DPI = 110
_AXIS_LABELS = ("x (along wall)", "y (up the wall)", "z (wall normal)")
_MAX_SCATTER_POINTS = 20000


def MakeFigures(
    log: Mapping[str, np.ndarray],
    metrics: Mapping[str, float],
    out_dir: pathlib.Path,
) -> list[pathlib.Path]:
    """Writes the nine result figures of the paper (Figs. 3-11) as PNG files.

    Args:
        log: The recorded run; see the module docstring for the keys, shapes
            and units. ``tau_wrist_external`` is optional.
        metrics: Event times [s] ``first_contact_time_s``, ``impact_time_s``,
            ``grinding_start_s``, ``grinding_end_s``; missing or NaN entries
            are not drawn. Other entries are ignored.
        out_dir: Directory for the files; created if it does not exist.

    Returns:
        The paths of the written files, in the order of :data:`FIGURE_FILES`
        (``fig03_position.png`` ... ``fig11_zmp.png``), then
        :data:`REMOVAL_FIGURE` if the log has a removal map
        (:data:`REMOVAL_LOG_KEYS`).

    Raises:
        KeyError: If a required log key is missing; the exception's argument
            is the name of the first missing key in :data:`LOG_KEYS` order.
        ValueError: If an entry has the wrong shape.
    """
    for key in LOG_KEYS:
        if key not in log:
            raise KeyError(key)
    data = _Validate(log)
    events = _Events(metrics)
    windows = _Windows(metrics)
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)

    makers = (
        _Fig03Position,
        _Fig04Velocity,
        _Fig05PositionError,
        _Fig06ReactionForces,
        _Fig07NormalForce,
        _Fig08ForceError,
        _Fig09Selection,
        _Fig10WristTorques,
        _Fig11Zmp,
    )
    paths = []
    for name, maker in zip(FIGURE_FILES, makers, strict=True):
        fig = _NewFigure()
        if maker is _Fig08ForceError:
            maker(fig, data, events, windows)
        elif maker is _Fig11Zmp:
            maker(fig, data, windows[1])
        else:
            maker(fig, data, events)
        path = out_dir / name
        fig.savefig(path, dpi=_DPI)
        fig.clear()  # Releases the artists; the figure has no pyplot manager.
        paths.append(path)
    if all(key in log for key in REMOVAL_LOG_KEYS):
        paths.append(RemovalFigure(log, metrics, out_dir / REMOVAL_FIGURE))
    return paths


def RemovalFigure(log: Mapping[str, np.ndarray], metrics: Mapping[str, float],
                  path: pathlib.Path) -> pathlib.Path:
    """Writes Fig. 12: the removal map [um], the disc centre's path, the intended region.

    Coordinates are those of the real wall's face frame G [mm]; the path is
    the log's ``p`` (the disc face centre) projected on it. The title gives
    the removal metrics (grinding.evaluation.removal_map.RemovalMetrics)
    found in ``metrics``.
    """
    depth = 1e6 * np.asarray(log["removal_depth_m"], float)
    region = np.asarray(log["removal_region"], bool)
    origin = 1e3 * np.asarray(log["removal_origin_m"], float).reshape(2)
    cell = 1e3 * float(log["removal_cell_m"])
    rows, columns = depth.shape
    extent = (origin[0], origin[0] + columns * cell, origin[1], origin[1] + rows * cell)
    fig = Figure(figsize=(8.0, 6.0), dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    image = ax.imshow(depth, origin="lower", extent=extent, cmap="magma", interpolation="nearest",
                      vmin=0.0, vmax=max(float(np.max(depth)), 1e-9))
    fig.colorbar(image, ax=ax, label="depth ground off [um]", shrink=0.85)
    if region.any():
        x = origin[0] + cell * (np.arange(columns) + 0.5)
        y = origin[1] + cell * (np.arange(rows) + 0.5)
        ax.contour(x, y, region.astype(float), levels=[0.5], colors="tab:cyan",
                   linewidths=1.2, linestyles="--")
        ax.plot([], [], color="tab:cyan", linestyle="--", label="intended region")
    X_WG = np.asarray(log["X_WG"], float)
    p = np.asarray(log["p"], float)
    p = p[np.all(np.isfinite(p), axis=1)]
    if p.size:
        xy = 1e3 * ((p - X_WG[:3, 3]) @ X_WG[:3, :3])[:, :2]
        near = np.abs(((p - X_WG[:3, 3]) @ X_WG[:3, :3])[:, 2]) < 0.01  # on the wall
        xy = np.where(near[:, None], xy, np.nan)
        ax.plot(xy[:, 0], xy[:, 1], color="tab:green", linewidth=1.0,
                label="disc centre's path (within 10 mm of the wall)")
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x along the wall [mm]")
    ax.set_ylabel("y up the wall [mm]")
    ax.legend(loc="upper right", fontsize="x-small", framealpha=0.7)

    def value(key: str, scale: float = 1.0, digits: int = 1) -> str:
        try:
            x = float(metrics.get(key, math.nan))
        except (TypeError, ValueError):
            x = math.nan
        return f"{scale * x:.{digits}f}" if math.isfinite(x) else "-"

    how = ("estimated from the F/T wrench and the commanded path"
           if bool(np.asarray(log["removal_estimated"])) else "simulated pressure field")
    ax.set_title(
        f"Fig. 12: Material removed from the wall ({how})\n"
        f"volume {value('removed_volume_mm3')} mm$^3$, energy {value('grinding_energy_J', 1e-3, 2)}"
        f" kJ\nin the intended region: mean depth {value('removal_depth_mean_um')} um, "
        f"uniformity (std/mean) {value('removal_uniformity', digits=2)}, "
        f"coverage {value('removal_coverage_fraction', 100.0)} %", fontsize="small")
    fig.savefig(path, dpi=_DPI)
    fig.clear()
    return pathlib.Path(path)


# ----------------------------------------------------------------------------
# Input handling.


def _Validate(log: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Converts the log to float arrays of checked shapes, wall-frame extras added."""
    t = np.asarray(log["t"], dtype=float).reshape(-1)
    n = t.shape[0]
    d: dict[str, np.ndarray] = {"t": t}

    def series(key: str, cols: int | None) -> np.ndarray:
        a = np.asarray(log[key], dtype=float)
        expected = (n,) if cols is None else (n, cols)
        if cols is None and a.ndim == 2 and a.shape[1] == 1:
            a = a[:, 0]
        if a.shape != expected:
            raise ValueError(f"log[{key!r}] has shape {a.shape}, expected {expected}")
        return a

    for key in ("r_d", "r_d_dot", "p", "v", "ft_force_S", "ft_torque_S"):
        d[key] = series(key, 3)
    for key in ("tau_wrist", "zmp_T"):
        d[key] = series(key, 2)
    for key in ("F_d", "F_filtered", "F_raw", "F_contact", "F_cmd", "S_f", "S_v"):
        d[key] = series(key, None)
    for key in OPTIONAL_LOG_KEYS:
        if key in log and log[key] is not None:
            d[key] = series(key, 2)

    R_WP = np.asarray(log["R_WP"], dtype=float)
    if R_WP.shape != (3, 3):
        raise ValueError(f"log['R_WP'] has shape {R_WP.shape}, expected (3, 3)")
    p_WP = np.asarray(log["p_WP"], dtype=float).reshape(-1)
    if p_WP.shape != (3,):
        raise ValueError(f"log['p_WP'] has shape {p_WP.shape}, expected (3,)")
    radius = np.asarray(log["disc_radius"], dtype=float)
    if radius.size != 1:
        raise ValueError(f"log['disc_radius'] has shape {radius.shape}, expected ()")
    d["disc_radius"] = np.asarray(float(radius.reshape(-1)[0]))

    # Wall frame P: rows are samples, so x_P = (x_W - p_WP) R_WP.
    d["r_d_P"] = (d["r_d"] - p_WP) @ R_WP
    d["p_P"] = (d["p"] - p_WP) @ R_WP
    d["r_d_dot_P"] = d["r_d_dot"] @ R_WP
    d["v_P"] = d["v"] @ R_WP
    return d


def _Events(metrics: Mapping[str, float]) -> list[tuple[str, float, str]]:
    """The finite event times as (label, time, colour), in time order."""
    return [(label, value, _EVENT_COLORS[key]) for key, label, value in EventsInOrder(metrics)]


def _Windows(metrics: Mapping[str, float]) -> list[tuple[float, float]]:
    """The force metrics' windows: touch-down, grinding (true force), filtered force."""
    def get(key):
        try:
            return float(metrics.get(key, math.nan))
        except (TypeError, ValueError):
            return math.nan
    contact, ramp_end, end = (get(k) for k in ("first_contact_time_s", "ramp_end_time_s",
                                               "grinding_end_s"))
    return [(contact, ramp_end), (ramp_end, end), (ramp_end + 0.5, end)]


# ----------------------------------------------------------------------------
# Plot helpers.


def _NewFigure() -> Figure:
    """A figure of the common size with an Agg canvas attached."""
    fig = Figure(figsize=_FIGSIZE_IN, dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _MarkEvents(ax, events: Sequence[tuple[str, float, str]]) -> None:
    """Draws the events as labelled dashed vertical lines."""
    for label, value, color in events:
        ax.axvline(value, color=color, linestyle="--", linewidth=1.0, label=label)


def _Finish(ax, ylabel: str, xlabel: str | None = "time t [s]") -> None:
    """Labels, grid and legend of one time-plot axes."""
    ax.set_ylabel(ylabel)
    if xlabel is not None:
        ax.set_xlabel(xlabel)
    ax.grid(True, alpha=0.4)
    # A fixed location: loc="best" is slow with many samples.
    ax.legend(loc="upper right", fontsize="x-small", framealpha=0.7)


def _Stacked(fig: Figure, rows: int) -> list:
    """``rows`` axes stacked vertically, sharing the time axis."""
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    return list(axes)


def _AxisComparison(
    fig: Figure,
    t: np.ndarray,
    command: np.ndarray,
    response: np.ndarray,
    names: tuple[str, str],
    unit: str,
    symbol: str,
    events: Sequence[tuple[str, float, str]],
) -> None:
    """Three stacked subplots, one per wall axis, command vs response."""
    axes = _Stacked(fig, 3)
    for i, ax in enumerate(axes):
        ax.plot(t, command[:, i], color="tab:blue", linestyle="--", label=names[0])
        ax.plot(t, response[:, i], color="tab:orange", label=names[1])
        _MarkEvents(ax, events)
        _Finish(ax, f"{symbol}{'xyz'[i]} [{unit}]", xlabel=None if i < 2 else "time t [s]")
        ax.set_title(_AXIS_LABELS[i], fontsize="small", loc="left")


# ----------------------------------------------------------------------------
# The figures.


def _Fig03Position(fig: Figure, d: dict, events) -> None:
    _AxisComparison(
        fig, d["t"], 1e3 * d["r_d_P"], 1e3 * d["p_P"],
        ("command $r_d$", "response $p$"), "mm", "", events,
    )
    fig.suptitle("Fig. 3: Position command-response (wall frame P)")


def _Fig04Velocity(fig: Figure, d: dict, events) -> None:
    _AxisComparison(
        fig, d["t"], 1e3 * d["r_d_dot_P"], 1e3 * d["v_P"],
        (r"command $\dot r_d$", "response $v$"), "mm/s", "v_", events,
    )
    fig.suptitle("Fig. 4: Velocity command-response (wall frame P)")


def _Fig05PositionError(fig: Figure, d: dict, events) -> None:
    t = d["t"]
    error_mm = 1e3 * (d["r_d_P"] - d["p_P"])
    axes = _Stacked(fig, 3)
    for i, ax in enumerate(axes):
        e = error_mm[:, i]
        finite = e[np.isfinite(e)]
        peak = f", max |e| = {np.max(np.abs(finite)):.1f} mm" if finite.size else ""
        ax.plot(t, e, color="tab:blue", label=f"$r_d - p${peak}")
        ax.axhline(0.0, color="black", linewidth=0.6)
        _MarkEvents(ax, events)
        _Finish(ax, f"e_{'xyz'[i]} [mm]", xlabel=None if i < 2 else "time t [s]")
        ax.set_title(_AXIS_LABELS[i], fontsize="small", loc="left")
    fig.suptitle("Fig. 5: Position command-response errors (wall frame P)")


def _Fig06ReactionForces(fig: Figure, d: dict, events) -> None:
    t = d["t"]
    ax_f, ax_m = _Stacked(fig, 2)
    colors = ("tab:red", "tab:green", "tab:blue")
    for i, c in enumerate(colors):
        ax_f.plot(t, d["ft_force_S"][:, i], color=c, linewidth=0.8, label=f"$f_{'xyz'[i]}$")
        ax_m.plot(t, d["ft_torque_S"][:, i], color=c, linewidth=0.8, label=f"$m_{'xyz'[i]}$")
    for ax in (ax_f, ax_m):
        _MarkEvents(ax, events)
    _Finish(ax_f, "force [N]", xlabel=None)
    _Finish(ax_m, "torque [N.m]")
    ax_f.set_title("F/T sensor force (sensor frame S)", fontsize="small", loc="left")
    ax_m.set_title("F/T sensor torque (sensor frame S)", fontsize="small", loc="left")
    fig.suptitle("Fig. 6: Reaction forces on the tool while grinding")


def _Fig07NormalForce(fig: Figure, d: dict, events) -> None:
    t = d["t"]
    ax = fig.subplots()
    ax.plot(t, d["F_raw"], color="tab:gray", linewidth=0.5, alpha=0.3, label="$F$ raw (F/T sensor)")
    ax.plot(t, d["F_d"], color="black", linestyle="--", linewidth=1.2, label="$F_d$ desired")
    ax.plot(t, d["F_cmd"], color="tab:blue", linewidth=1.0, label="$F_{cmd}$ command")
    ax.plot(t, d["F_filtered"], color="tab:orange", linewidth=1.4, label="$F$ filtered (response)")
    ax.plot(t, d["F_contact"], color="tab:green", linestyle=":", linewidth=1.4,
            label="$F_{contact}$ ground truth")
    _MarkEvents(ax, events)
    _Finish(ax, "normal force [N]")
    ax.set_title("Fig. 7: The command and response of normal force on the wall")


def _Fig08ForceError(fig: Figure, d: dict, events, windows) -> None:
    t = d["t"]
    filtered = d["F_d"] - d["F_filtered"]
    true = d["F_d"] - d["F_contact"]
    ax = fig.subplots()
    for (start, end), color, label in zip(windows, ("tab:purple", "tab:green", "tab:olive"), (
            "touch-down (ramp error, peak)", "grinding (true-force errors)",
            "filtered-force errors"), strict=True):
        if math.isfinite(start) and math.isfinite(end) and end > start:
            ax.axvspan(start, end, color=color, alpha=0.10, label=label)
    ax.plot(t, true, color="tab:green", linewidth=0.8, alpha=0.8,
            label=r"$F_d - F_{contact}$ (true)")
    ax.plot(t, filtered, color="tab:blue", linewidth=1.0, label=r"$F_d - F_{filtered}$")
    ax.axhline(FORCE_ERROR_BOUND_N, color="tab:red", linestyle="-.", linewidth=1.0,
               label=rf"$\pm${FORCE_ERROR_BOUND_N:g} N bound (paper)")
    ax.axhline(-FORCE_ERROR_BOUND_N, color="tab:red", linestyle="-.", linewidth=1.0)
    ax.axhline(0.0, color="black", linewidth=0.6)
    _MarkEvents(ax, events)
    _Finish(ax, "normal force error [N]")
    title = "Fig. 8: Normal force command-response errors"
    shown = [(name, e[np.isfinite(e)]) for name, e in (("filtered", filtered), ("true", true))]
    shown = [(name, e) for name, e in shown if e.size]
    if shown:
        name, peak = max(((name, float(np.max(np.abs(e)))) for name, e in shown),
                         key=lambda x: x[1])
        title += f"\n(largest |e| shown: {peak:.1f} N, {name} force)"
    ax.set_title(title)


def _Fig09Selection(fig: Figure, d: dict, events) -> None:
    t = d["t"]
    ax = fig.subplots()
    ax.plot(t, d["S_f"], color="tab:red", linewidth=1.4, label="$S_f$ (1,1) force selection")
    ax.plot(t, d["S_v"], color="tab:blue", linewidth=1.4, linestyle="--",
            label="$S_v$ (1,1) velocity selection")
    _MarkEvents(ax, events)
    ax.set_ylim(-0.05, 1.05)
    _Finish(ax, "selection element along the wall normal [-]")
    ax.set_title("Fig. 9: Smooth switching from position to force control")


def _Fig10WristTorques(fig: Figure, d: dict, events) -> None:
    t = d["t"]
    ax = fig.subplots()
    colors = ("tab:blue", "tab:orange")
    for i, c in enumerate(colors):
        ax.plot(t, d["tau_wrist"][:, i], color=c, linewidth=1.0,
                label=f"$\\tau_{i + 5}$ joint {i + 5}")
    if "tau_wrist_external" in d:
        for i, c in enumerate(colors):
            ax.plot(t, d["tau_wrist_external"][:, i], color=c, linewidth=1.0, linestyle=":",
                    label=f"$\\tau_{{ext,{i + 5}}}$ joint {i + 5} external")
    ax.axhline(0.0, color="black", linewidth=0.6)
    _MarkEvents(ax, events)
    _Finish(ax, "joint torque [N.m]")
    ax.set_title("Fig. 10: The reaction torques on 5th and 6th joints")


def _Fig11Zmp(fig: Figure, d: dict, window: tuple[float, float]) -> None:
    """The zero-moment point over the grinding window, the samples the metric counts.

    The share inside is computed as ``zmp_inside_fraction`` and
    ``zmp_ft_inside_fraction`` are (grinding.evaluation.metrics): over the
    samples of [t_impact + w, the path's end], a sample without contact
    (NaN) counting as outside; without a finite window, every sample. The
    axes show the disc; points beyond them are counted in the legend.
    """
    radius_mm = 1e3 * float(d["disc_radius"])
    has_radius = math.isfinite(radius_mm) and radius_mm > 0.0
    t = d["t"]
    start, end = window
    if math.isfinite(start) and math.isfinite(end) and end > start:
        in_window = (t >= start) & (t <= end)
        span = f"{start:.2f}-{end:.2f} s"
    else:
        in_window, span = np.ones(t.size, bool), "whole run"
    extent = 1.15 * (radius_mm if has_radius else 100.0)
    ax = fig.subplots()
    if has_radius:
        phi = np.linspace(0.0, 2.0 * math.pi, 361)
        ax.plot(radius_mm * np.cos(phi), radius_mm * np.sin(phi), color="black",
                linewidth=1.5, label=f"disc outline (r = {radius_mm:.1f} mm)")
    ax.plot([0.0], [0.0], marker="+", color="black", markersize=10, linestyle="none",
            label="disc centre")
    shares = []
    for key, name, color in (("zmp_T", "centre of pressure (contact wrench)", "tab:blue"),
                             ("zmp_ft_T", "ZMP from the F/T wrench", "tab:orange")):
        if key not in d:
            continue
        zmp_mm = 1e3 * d[key][in_window]
        r = np.hypot(zmp_mm[:, 0], zmp_mm[:, 1])
        share = InsideShare(d[key][in_window], radius_mm / 1e3 if has_radius else math.inf)
        shares.append(f"{name}: {100.0 * share:.1f} % inside" if r.size
                      else f"{name}: no samples")
        pts = zmp_mm[np.isfinite(r)]
        if pts.shape[0] == 0:
            continue
        stride = max(1, pts.shape[0] // _MAX_SCATTER_POINTS)
        shown = np.all(np.abs(pts) <= extent, axis=1)
        ax.scatter(pts[shown][::stride, 0], pts[shown][::stride, 1], s=3, color=color,
                   label=name + (f" ({int(np.sum(~shown))} beyond the axes)"
                                 if not shown.all() else ""))
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlim(-extent, extent)
    ax.set_ylim(-extent, extent)
    ax.set_xlabel("x (tool frame T) [mm]")
    ax.set_ylabel("y (tool frame T) [mm]")
    ax.grid(True, alpha=0.4)
    ax.legend(loc="upper right", fontsize="x-small", framealpha=0.7)
    ax.set_title(f"Fig. 11: Zero-moment point in the tool frame, grinding ({span})\n"
                 + ("\n".join(shares) if shares else "no contact"), fontsize="small")
