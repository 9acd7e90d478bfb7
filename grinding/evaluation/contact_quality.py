"""The touch-down compared across contact strategies: the smooth transition and the baselines.

Each variant (``VARIANTS``) runs the ``Short`` scenario (one 3 cm stroke)
from the same start at each approach speed ``task.approach_speed_m_per_s``;
the path reaches the wall at that speed (grinding.control.trajectory.
ApproachDepth; the approach also ends deeper than the impedance's setpoint),
and the dwell on the wall is 2.5 s (to see the force settle before the
stroke). The safety supervisor only records (a baseline's impact must be
measured, not cut short). The variants: the default smooth controller, the
previous default (without the approach schedule, the distance estimate, the
ramp from the felt contact and the wrist's lead:
grinding.evaluation.impact_study's row), the hard switch, the impedance and
the admittance baselines. The fair comparison of the smooth transition with
the hard switch, on the same felt contact and force law, over seeds and noise levels,
is the impact study (grinding.evaluation.impact_study,
benchmarks/impact.md); this one shows where every strategy stands.

Per run: the metrics of ``metrics.json`` (the impact's among them:
ImpactMetrics), the largest one-tick step of S_f, the settling time (from
the first contact until the true force stays within 2 N of F_final, up to
the stroke's start; null if it never does) and the supervisor's first trip.
The runs go through the sweep engine (``grinding.evaluation.studies``, Dask).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from grinding.config import LoadScenario, Scenario
from grinding.evaluation.cells import Cell
from grinding.evaluation.impact_study import PREVIOUS_DEFAULT_SETS
from grinding.evaluation.studies import RunPoints, SweepPoint

SETTLE_BAND_N = 2.0
SPEEDS_MM_S = (5.0, 15.0, 50.0, 100.0)
CONTACT_N = 0.5  # true contact force that counts as touching (as grinding.evaluation.metrics)
# (label, controller, extra --set overrides).
VARIANTS = (
    ("smooth", "smooth", ()),
    ("smooth, previous default", "smooth", PREVIOUS_DEFAULT_SETS),
    ("hard-switch", "hard-switch", ()),
    ("impedance", "impedance", ()),
    ("admittance", "admittance", ()),
)
QUALITY_KEYS = ("contact_speed_mm_s", "impact_excess_N", "impact_impulse_Ns",
                "touchdown_contact_losses", "ramp_lead_s", "touchdown_peak_N",
                "contact_force_max_N", "force_error_ramp_max_N", "force_error_rms_N",
                "path_error_max_mm", "free_space_error_max_mm", "completed", "safety_stop")


def SweepOverrides(scenario: Scenario, speed: float, dwell_s: float = 2.5) -> list[str]:
    """The approach at ``speed`` [m/s], still at that speed when it reaches the wall.

    The path's own ApproachDepth reaches the wall at speed; the impedance's
    setpoint must lie within the path's depth too.
    """
    from grinding.model.cell_model import ContactCompliance

    k = scenario.task
    depth = k.force_N * (1.0 / scenario.baselines.impedance_stiffness_N_per_m
                         + ContactCompliance(scenario))
    overtravel = max(k.approach_overtravel_m, depth + 0.001)
    return [f"task.approach_speed_m_per_s={speed}", f"task.approach_overtravel_m={overtravel}",
            f"task.dwell_s={dwell_s}", "safety.enabled=false"]


def ContactQuality(metrics: dict, log: dict, force_N: float) -> dict:
    """The contact figures of one run (see the module doc)."""
    t, F = log["t"], log["F_contact"]
    touching = np.flatnonzero(F > CONTACT_N)
    out = {key: metrics.get(key, math.nan) for key in QUALITY_KEYS if key in metrics}
    out["completed"] = bool(metrics.get("completed", False))
    out["safety_stop"] = metrics.get("safety_stop")
    out["S_f_max_step"] = float(np.max(np.abs(np.diff(log["S_f"])))) if t.size > 1 else math.nan
    out["settling_time_s"] = math.nan
    start = metrics.get("grinding_start_s")
    start = math.inf if start is None else float(start)
    if touching.size:
        t_c = float(t[int(touching[0])])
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
        log = {k: data[k] for k in ("t", "F_contact", "S_f")}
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




COLUMNS = (
    ("variant", "variant", None), ("approach_speed_mm_s", "approach [mm/s]", 0),
    ("contact_speed_mm_s", "at contact [mm/s]", 1),
    ("impact_excess_N", "excess over F_d, 0.1 s [N]", 1),
    ("impact_impulse_Ns", "its impulse [N.s]", 3),
    ("touchdown_contact_losses", "contact losses", 0),
    ("touchdown_peak_N", "touch-down peak [N]", 1),
    ("settling_time_s", "settling to 2 N [s]", 2), ("force_error_rms_N", "force_error_rms_N", 2),
    ("path_error_max_mm", "path_error_max_mm", 1),
    ("S_f_max_step", "S_f max step", 3), ("completed", "completed", None),
    ("safety_stop", "supervisor would trip", None),
)


def QualityMarkdown(rows: list[dict]) -> list[str]:
    """The comparison's table: every run."""
    out = ["| " + " | ".join(title for _, title, _ in COLUMNS) + " |",
           "|" + "---|" * len(COLUMNS)]
    for r in rows:
        out.append("| " + " | ".join(
            (Cell(r.get(k), d) if d is not None else
             ("yes" if r.get(k) is True else "no" if r.get(k) is False else Cell(r.get(k))))
            for k, _, d in COLUMNS) + " |")
    return out


def ImpactPlot(rows: list[dict], path: Path) -> None:
    """The impact's excess over F_d against approach speed, one line per variant (a small PNG)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.5, 3.6), dpi=80)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for variant in dict.fromkeys(r["variant"] for r in rows):
        pts = sorted((r["approach_speed_mm_s"], r.get("impact_excess_N")) for r in rows
                     if r["variant"] == variant)
        y = [float(p[1]) if p[1] not in (None, "") and math.isfinite(float(p[1])) else np.nan
             for p in pts]
        ax.plot([p[0] for p in pts], y, marker="o", label=variant)
    ax.set_xlabel("approach speed [mm/s]")
    ax.set_ylabel("excess over F_d [N]")
    ax.set_xscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("The impact: the largest true force less F_d within 0.1 s of the touch",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
