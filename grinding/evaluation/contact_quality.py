"""The touch-down compared across contact strategies, and what earns the smooth one its result.

Each variant (``VARIANTS``) runs the ``Short`` scenario (one 3 cm stroke)
from the same start at each approach speed ``task.approach_speed_m_per_s``.
So that the path still moves at that speed when the disc reaches the wall,
its approach ends ``max(task.approach_overtravel_m, braking distance + 2 mm,
the impedance's setpoint depth + 1 mm)`` behind the face (the same path for
every variant), and the dwell on the wall is 2.5 s (to see the force settle
before the stroke). The safety supervisor only records (a baseline's impact
must be measured, not cut short).

The fair comparison. Every variant with a force channel gets the same force
damping D_f and the same force feedback (matched, ``gains.force_feedback``)
from the same moment, the felt contact (the filtered F/T force crossing the
contact threshold): the hard switch cannot have them earlier (its S_f is 0
until it switches), and the felt contact is the one moment every controller
observes the same way. ``smooth, D_f from contact`` is the smooth transition
on those terms; the default ``smooth`` adds the approach braking (D_f acting
through S_f before contact) and ``smooth, no D_f`` has no damping at all. So
per speed the touch-down peak splits into what the transition itself earns
(hard switch against ``smooth, D_f from contact``) and what the approach
braking earns (that against the default). The impedance baseline's
damping is its Cartesian D (no separate force channel) and the admittance's
its admittance D, both on from the start of the run.

Per run: the metrics of ``metrics.json``, the disc's normal speed just before
first contact, the largest one-tick step of S_f, the settling time (from the
first contact until the true force stays within 2 N of F_final, up to the
stroke's start; null if it never does) and the supervisor's first trip. The
runs go through the sweep engine (``grinding.evaluation.sweep``, Dask).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from grinding.config import LoadScenario, Scenario
from grinding.evaluation.sweep import RunPoints, SweepPoint

SETTLE_BAND_N = 2.0
SPEEDS_MM_S = (5.0, 15.0, 50.0, 100.0)
CONTACT_N = 0.5  # true contact force that counts as touching (as grinding.evaluation.metrics)
# (label, controller, extra --set overrides).
VARIANTS = (
    ("smooth", "smooth", ()),
    ("smooth, D_f from contact", "smooth", ("gains.approach_damping=false",)),
    ("smooth, no D_f", "smooth", ("gains.force_damping_Ns_per_m=0",)),
    ("hard-switch", "hard-switch", ()),
    ("impedance", "impedance", ()),
    ("admittance", "admittance", ()),
)
FAIR = "smooth, D_f from contact"
QUALITY_KEYS = ("impact_overshoot_N", "touchdown_peak_N", "contact_force_max_N",
                "force_error_ramp_max_N", "force_error_rms_N", "path_error_max_mm",
                "free_space_error_max_mm", "completed", "safety_stop")


def BrakingDistance(speed: float, a_max: float, j_max: float) -> float:
    """How far the path's smooth trapezoid travels while stopping from ``speed`` [m]."""
    from grinding.control.trajectory import SmoothTrapezoid

    profile = SmoothTrapezoid(10.0 * speed + 1.0, speed, a_max, j_max)
    return profile.peak_velocity * profile.accel_time / 2.0


def SweepOverrides(scenario: Scenario, speed: float, dwell_s: float = 2.5) -> list[str]:
    """The approach at ``speed`` [m/s], still at that speed when it reaches the wall."""
    from grinding.model.cell_model import ContactCompliance

    k = scenario.task
    depth = k.force_N * (1.0 / scenario.baselines.impedance_stiffness_N_per_m
                         + ContactCompliance(scenario))
    overtravel = max(k.approach_overtravel_m,
                     BrakingDistance(speed, k.a_max_m_per_s2, k.j_max_m_per_s3) + 0.002,
                     depth + 0.001)
    return [f"task.approach_speed_m_per_s={speed}", f"task.approach_overtravel_m={overtravel}",
            f"task.dwell_s={dwell_s}", "safety.enabled=false"]


def ContactQuality(metrics: dict, log: dict, force_N: float) -> dict:
    """The contact figures of one run (see the module doc)."""
    t, F = log["t"], log["F_contact"]
    n_W = log["R_WP"][:, 2]
    touching = np.flatnonzero(F > CONTACT_N)
    out = {key: metrics.get(key, math.nan) for key in QUALITY_KEYS if key in metrics}
    out["completed"] = bool(metrics.get("completed", False))
    out["safety_stop"] = metrics.get("safety_stop")
    out["S_f_max_step"] = float(np.max(np.abs(np.diff(log["S_f"])))) if t.size > 1 else math.nan
    out["contact_speed_mm_s"] = math.nan
    out["settling_time_s"] = math.nan
    start = metrics.get("grinding_start_s")
    start = math.inf if start is None else float(start)
    if touching.size:
        i = int(touching[0])
        out["contact_speed_mm_s"] = -1000.0 * float(log["v"][max(i - 1, 0)] @ n_W)
        t_c = float(t[i])
        window = (t >= t_c) & (t < start)
        outside = np.flatnonzero(window & (np.abs(F - force_N) > SETTLE_BAND_N))
        last = int(np.flatnonzero(window)[-1]) if window.any() else -1
        if last >= 0 and (outside.size == 0 or outside[-1] < last):
            settled = t_c if outside.size == 0 else float(t[outside[-1] + 1])
            out["settling_time_s"] = settled - t_c
    return out


def _Summary(point: SweepPoint, folder: Path, code: int) -> dict:
    """The contact figures from a run's folder (on the worker, beside its files)."""
    del code
    metrics = json.loads((folder / "metrics.json").read_text())
    with np.load(folder / "log.npz") as data:
        log = {k: data[k] for k in ("t", "F_contact", "R_WP", "S_f", "v")}
    return ContactQuality(metrics, log, float(point.values["force_N"]))


def RunContactQuality(out_dir: Path, speeds_mm_s=SPEEDS_MM_S, variants=VARIANTS,
                      overrides=("camera.enabled=false",), dwell_s: float = 2.5,
                      workers: int | None = None, echo=print) -> list[dict]:
    """Every variant at every approach speed on ``Short``; rows in (variant, speed) order."""
    base = LoadScenario(name="Short", overrides=list(overrides))
    points = []
    for label, controller, extra in variants:
        for speed in speeds_mm_s:
            sets = [*SweepOverrides(base, speed / 1000.0, dwell_s), *extra]
            name = f"{label.replace(', ', '-').replace(' ', '_')}-{speed:g}"
            points.append(SweepPoint(name, sets, {"variant": label, "approach_speed_mm_s": speed,
                                                  "force_N": base.task.force_N},
                                     controller=controller))
    return RunPoints(points, out_dir, scenario_name="Short", common_sets=list(overrides),
                     summarize=_Summary, workers=workers, echo=echo)


# A share of the touch-down reduction is given only when the reduction is at
# least this much [N]: a share of a reduction within the runs' noise (tenths of
# a newton) says nothing.
MIN_REDUCTION_N = 1.0


def Attribution(rows: list[dict]) -> list[dict]:
    """Per speed: the touch-down peak of the hard switch, the fair smooth and the default,
    and the shares of the reduction earned by the transition and by the approach braking
    (the transition's share NaN unless the reduction is at least MIN_REDUCTION_N)."""
    def peak(variant, speed):
        row = next((r for r in rows if r["variant"] == variant
                    and r["approach_speed_mm_s"] == speed), None)
        return math.nan if row is None else float(row.get("touchdown_peak_N") or math.nan)

    out = []
    for speed in sorted({r["approach_speed_mm_s"] for r in rows}):
        hard, fair, default = (peak(v, speed) for v in ("hard-switch", FAIR, "smooth"))
        total = hard - default
        entry = {"approach_speed_mm_s": speed, "hard_switch_N": hard, "smooth_fair_N": fair,
                 "smooth_default_N": default, "smooth_no_damping_N": peak("smooth, no D_f", speed),
                 "reduction_N": total, "by_transition_N": hard - fair,
                 "by_approach_braking_N": fair - default}
        entry["transition_share"] = ((hard - fair) / total if total >= MIN_REDUCTION_N
                                     else math.nan)
        out.append(entry)
    return out


def _fmt(value, digits: int = 1) -> str:
    try:
        x = float(value)
    except (TypeError, ValueError):
        return "—" if value in (None, "") else str(value)
    if isinstance(value, bool):
        return "yes" if value else "no"
    return f"{x:.{digits}f}" if math.isfinite(x) else "—"


COLUMNS = (
    ("variant", "variant", None), ("approach_speed_mm_s", "approach [mm/s]", 0),
    ("contact_speed_mm_s", "at contact [mm/s]", 1),
    ("touchdown_peak_N", "touch-down peak [N]", 1),
    ("impact_overshoot_N", "overshoot over F_d [N]", 1),
    ("force_error_ramp_max_N", "ramp error max [N]", 1),
    ("settling_time_s", "settling to 2 N [s]", 2), ("force_error_rms_N", "force_error_rms_N", 2),
    ("path_error_max_mm", "path_error_max_mm", 1),
    ("S_f_max_step", "S_f max step", 3), ("completed", "completed", None),
    ("safety_stop", "supervisor would trip", None),
)


def QualityMarkdown(rows: list[dict]) -> list[str]:
    """The comparison's tables: every run, then the attribution per speed."""
    out = ["| " + " | ".join(title for _, title, _ in COLUMNS) + " |",
           "|" + "---|" * len(COLUMNS)]
    for r in rows:
        out.append("| " + " | ".join(
            (_fmt(r.get(k), d) if d is not None else
             ("yes" if r.get(k) is True else "no" if r.get(k) is False else _fmt(r.get(k))))
            for k, _, d in COLUMNS) + " |")
    out += ["", "Where the smooth controller's smaller touch-down peak comes from, per "
            "approach speed (touch-down peak, the largest true contact force from the first "
            "contact to the end of the force ramp):", "",
            "| approach [mm/s] | hard switch [N] | smooth, D_f from contact [N] | smooth "
            "(default) [N] | smooth, no D_f [N] | by the transition [N] | by the approach "
            "braking [N] | transition's share |", "|---|---|---|---|---|---|---|---|"]
    for a in Attribution(rows):
        out.append(f"| {a['approach_speed_mm_s']:.0f} | {_fmt(a['hard_switch_N'])} | "
                   f"{_fmt(a['smooth_fair_N'])} | {_fmt(a['smooth_default_N'])} | "
                   f"{_fmt(a['smooth_no_damping_N'])} | {_fmt(a['by_transition_N'])} | "
                   f"{_fmt(a['by_approach_braking_N'])} | "
                   + (f"{100 * a['transition_share']:.0f} %"
                      if math.isfinite(a["transition_share"]) else "—") + " |")
    return out


def ImpactPlot(rows: list[dict], path: Path) -> None:
    """The touch-down peak against approach speed, one line per variant (a small PNG)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.5, 3.6), dpi=80)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for variant in dict.fromkeys(r["variant"] for r in rows):
        pts = sorted((r["approach_speed_mm_s"], r.get("touchdown_peak_N")) for r in rows
                     if r["variant"] == variant)
        y = [float(p[1]) if p[1] not in (None, "") and math.isfinite(float(p[1])) else np.nan
             for p in pts]
        ax.plot([p[0] for p in pts], y, marker="o", label=variant)
    ax.set_xlabel("approach speed [mm/s]")
    ax.set_ylabel("touch-down peak [N]")
    ax.set_xscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("Touch-down peak (largest true contact force until F_d = F_final)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
