"""The fair impact study: the smooth transition against a hard switch, on the same terms.

``grinding-bench --impact`` (``benchmarks/impact.md``, ``impact.json``,
``impact.png``). The paper's claim is that the smooth transition (Eq. 9-13)
touches the wall without the impact a switch from position to force control
has. A comparison that can show it shares everything but the transition:

- the same path (``Short``'s first waypoint, approached from the same start
  pose) at the same approach speed, reached at that speed (the path's
  ApproachDepth), the same seeds (the F/T noise, the distance's noise);
- the same force law after the switch (the row's gains, through the same
  ``MakeForceLoop``) and the same felt contact (the filtered F/T force
  crossing the same contact threshold, when the hard switch's S_f steps to
  1). What starts F_d's ramp is the row's (``gains.force_ramp_start``): in
  the default row both ramp from the felt contact; in
  the rows "as printed" and "previous default" each ramps from its own
  t_impact, the hard switch's at its switch (the felt contact) and the
  smooth transition's when its S_f reaches 1 (Eq. 9 on the measured D_wall)
  or, in the previous default, at the felt contact if that is sooner;
- a metric that can see an impact (grinding.evaluation.metrics.ImpactMetrics):
  the contact speed, the force's excess over F_d in the first 100 ms, its
  impulse, the contact losses in the touch-down, and where the ramp began.

The grid: the rows (``ROWS``: the paper as printed, the previous default
without this study's transition, the default) x both controllers x the
approach speeds 5, 15, 50, 100 mm/s x a D_wall noise of 0.2 mm and of 1 mm
(the paper's camera precision) x 10 seeds (``--seeds N``: the first N). Each
cell reports the mean, the standard deviation and the worst seed of each
metric, and the approach time (to the first true contact) and its excess over the hard switch's
constant-speed approach, seed by seed. The default row is held to TARGETS.
Every run records its supervisor's trips without acting on them (a baseline's
impact must be measured, not cut short) and ends after the dwell on the
wall, before the stroke.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from grinding.config import LoadScenario
from grinding.config.outputs import AtomicPath, WriteText
from grinding.evaluation.metrics import IMPACT_WINDOW_S, WriteStrictJson
from grinding.evaluation.studies import (
    Finite,
    ReadResultsCsv,
    ReusableRows,
    RunPoints,
    SweepPoint,
)

SCENARIO = "Short"
SPEEDS_MM_S = (5.0, 15.0, 50.0, 100.0)
NOISES_MM = (0.2, 1.0)
SEEDS = tuple(range(10))
CONTROLLERS = ("smooth", "hard-switch")
# How long the disc dwells on the wall before the run ends [s]: the ramp (w =
# 1 s) and half a second of the force settling, the touch-down's windows.
DWELL_S = 1.5


@dataclass(frozen=True)
class Row:
    """A row of the study: a law (scenario and overrides) that both controllers run."""

    label: str
    scenario: str
    sets: tuple[str, ...]
    what: str


# The default before the impact study's transition: its switches off.
PREVIOUS_DEFAULT_SETS = ("transition.distance_filter_time_s=0",
                         "transition.approach_schedule=false", "gains.force_ramp_start=latch",
                         "gains.wrist_setpoint_lead=false")
ROWS = (
    Row("as printed", "PaperAsPrinted", (),
        "the paper's law as printed (PaperAsPrinted): Eq. 9 on the measured D_wall, Eq. 13's "
        "ramp from S_f reaching 1 (the hard switch's from its switch), Eq. 7 against F_d, no "
        "damping"),
    Row("previous default", SCENARIO, PREVIOUS_DEFAULT_SETS,
        "the default before this study's transition: matched feedback, force damping and the "
        "approach braking, the ramp from t_impact (S_f reaching 1 or the felt contact), the "
        "measured D_wall"),
    Row("default", SCENARIO, (),
        "the default: D_wall fused with the kinematics, the approach scheduled by it to a "
        "2 mm/s creep, F_d holding the touch force until the felt contact and ramping from it, "
        "the wrist's setpoints led by the KUKA damping's lag"),
)
DEFAULT_ROW = "default"
# The Short path for every row (PaperAsPrinted has the Paper path).
PATH_SETS = ("task.waypoints_m=[[-0.06,0.0],[-0.03,0.0]]",)
# The metrics each cell summarizes: (key, label, unit, digits).
METRICS = (
    ("contact_speed_mm_s", "contact speed", "mm/s", 1),
    ("impact_excess_N", "excess over F_d", "N", 1),
    ("impact_impulse_Ns", "excess impulse", "N.s", 3),
    ("touchdown_contact_losses", "contact losses", "", 0),
    ("ramp_lead_s", "ramp lead", "s", 3),
    ("first_contact_time_s", "approach time", "s", 2),
)


@dataclass(frozen=True)
class Target:
    """A bound the default row's smooth transition must keep at every seed and grid cell."""

    key: str
    label: str
    op: str  # "<=" or "=="
    goal: float

    def IsMet(self, value) -> bool:
        """Whether ``value`` keeps the bound (NaN never does)."""
        x = Finite(value)
        if math.isnan(x):
            return False
        return x <= self.goal if self.op == "<=" else x == self.goal


TARGETS = (
    Target("contact_speed_mm_s", "contact speed [mm/s]", "<=", 3.0),
    Target("impact_excess_N", "excess over F_d in the first 0.1 s [N]", "<=", 2.0),
    Target("touchdown_contact_losses", "contact losses in the touch-down", "==", 0.0),
    Target("extra_approach_s", "approach time over the hard switch's [s]", "<=", 1.0),
)


def PointSets(row: Row, speed_mm_s: float, noise_mm: float, seed: int) -> list[str]:
    """The ``--set`` overrides of one run of the grid."""
    return [*PATH_SETS, *row.sets, f"task.approach_speed_m_per_s={speed_mm_s / 1000.0}",
            f"control.distance_noise_std_m={noise_mm / 1000.0}", f"seed={seed}",
            f"task.dwell_s={DWELL_S}", "safety.enabled=false", "camera.enabled=false"]


def RunDuration(row: Row, sets: Sequence[str]) -> float:
    """The run's end [s]: the dwell's end on the wall, before the stroke."""
    from grinding.control.trajectory import MakePath

    path = MakePath(LoadScenario(name=row.scenario, overrides=list(sets)))
    return float(path.segment_start_times[1])


def ImpactPoints(rows=ROWS, speeds_mm_s=SPEEDS_MM_S, noises_mm=NOISES_MM, seeds=SEEDS,
                 controllers=CONTROLLERS) -> list[tuple[Row, SweepPoint]]:
    """Every run of the grid, as (row, point), grouped by row."""
    out = []
    for i, row in enumerate(rows):
        for controller in controllers:
            for speed in speeds_mm_s:
                for noise in noises_mm:
                    for seed in seeds:
                        sets = PointSets(row, speed, noise, seed)
                        name = f"r{i}-{controller}-v{speed:g}-n{noise:g}-s{seed}"
                        out.append((row, SweepPoint(
                            name, sets, {"row": row.label, "controller": controller,
                                         "approach_speed_mm_s": speed, "noise_mm": noise,
                                         "seed": seed},
                            controller=controller, duration_s=RunDuration(row, sets))))
    return out


def RunImpactStudy(out_dir: Path, rows=ROWS, speeds_mm_s=SPEEDS_MM_S, noises_mm=NOISES_MM,
                   seeds=SEEDS, workers: int | None = None, echo=print,
                   resume: bool = False) -> dict:
    """Runs the grid (on Dask, a run per point) and returns the study's results.

    With ``resume``, a point whose row is already in its row's results.csv
    under ``out_dir`` with the same settings (its ``--set`` overrides), and
    that ran, is not run again: an interrupted study goes on where it stopped.
    """
    runs: list[dict] = []
    planned = ImpactPoints(rows, speeds_mm_s, noises_mm, seeds)
    for row in rows:
        points = [p for r, p in planned if r is row]
        folder = Path(out_dir) / row.label.replace(" ", "_")
        finished = FinishedRows(folder, points) if resume else {}
        if finished:
            echo(f"{row.label}: {len(finished)} of {len(points)} runs reused from "
                 f"{folder / 'results.csv'}")
        runs += RunPoints([p for p in points if p.name not in finished], folder,
                          scenario_name=row.scenario, workers=workers, echo=echo,
                          finished=list(finished.values()))
    return Summarize(runs, rows)


def FinishedRows(folder: Path, points: Sequence[SweepPoint]) -> dict[str, dict]:
    """The rows of ``folder``'s results.csv that are these points' (same settings) and ran
    (grinding.evaluation.studies.ReusableRows)."""
    csv_file = Path(folder) / "results.csv"
    return ReusableRows(ReadResultsCsv(csv_file) if csv_file.is_file() else [], points)


def _Stats(values: list[float], worst: str = "max") -> dict:
    x = np.array([Finite(v) for v in values], float)
    finite = x[np.isfinite(x)]
    if finite.size == 0:
        return {"mean": math.nan, "sd": math.nan, "worst": math.nan, "n": 0,
                "missing": int(x.size)}
    return {"mean": float(finite.mean()), "sd": float(finite.std(ddof=0)),
            "worst": float(finite.max() if worst == "max" else finite.min()),
            "n": int(finite.size), "missing": int(x.size - finite.size)}


def Summarize(runs: list[dict], rows=ROWS) -> dict:
    """The cells (row, controller, speed, noise) of the runs, the comparison and the targets.

    ``extra_approach_s`` of a smooth run is its first contact's time less the
    hard switch's of the same row, speed, noise and seed (NaN without one).
    A run that did not run (no metrics) counts as missing in every statistic
    and fails every target.
    """
    index = {(r.get("row"), r.get("controller"), Finite(r.get("approach_speed_mm_s")),
              Finite(r.get("noise_mm")), r.get("seed")): r for r in runs}
    for r in runs:
        if r.get("controller") == "smooth":
            hard = index.get((r.get("row"), "hard-switch", Finite(r.get("approach_speed_mm_s")),
                              Finite(r.get("noise_mm")), r.get("seed")))
            r["extra_approach_s"] = (Finite(r.get("first_contact_time_s"))
                                     - Finite((hard or {}).get("first_contact_time_s")))
    cells = []
    labels = [row.label for row in rows]
    keys = sorted({(r.get("row"), r.get("controller"), Finite(r.get("approach_speed_mm_s")),
                    Finite(r.get("noise_mm"))) for r in runs},
                  key=lambda k: (labels.index(k[0]) if k[0] in labels else 99,
                                 CONTROLLERS.index(k[1]) if k[1] in CONTROLLERS else 99,
                                 k[2], k[3]))
    for label, controller, speed, noise in keys:
        group = [r for r in runs if (r.get("row"), r.get("controller"),
                                     Finite(r.get("approach_speed_mm_s")),
                                     Finite(r.get("noise_mm"))) == (label, controller, speed,
                                                                    noise)]
        cell = {"row": label, "controller": controller, "approach_speed_mm_s": speed,
                "noise_mm": noise, "seeds": len(group),
                "failed": sum(1 for r in group if r.get("error"))}
        for key, *_ in METRICS:
            cell[key] = _Stats([r.get(key) for r in group])
        if controller == "smooth":
            cell["extra_approach_s"] = _Stats([r.get("extra_approach_s") for r in group])
        cells.append(cell)
    return {"runs": runs, "cells": cells, "comparison": Comparison(cells),
            "targets": TargetResults(runs), "rows": [row.__dict__ for row in rows],
            "impact_window_s": IMPACT_WINDOW_S}


def Comparison(cells: list[dict]) -> list[dict]:
    """Per (row, speed, noise): which controller touches down softer, from the worst seed.

    Softer is the lower worst-seed excess over F_d (the impact the wall takes);
    the contact speeds and impulses are given beside it.
    """
    by = {(c["row"], c["controller"], c["approach_speed_mm_s"], c["noise_mm"]): c
          for c in cells}
    out = []
    for (label, controller, speed, noise), smooth in by.items():
        if controller != "smooth":
            continue
        hard = by.get((label, "hard-switch", speed, noise))
        if hard is None:
            continue
        entry = {"row": label, "approach_speed_mm_s": speed, "noise_mm": noise}
        for key in ("impact_excess_N", "contact_speed_mm_s", "impact_impulse_Ns"):
            entry[f"smooth_{key}"] = smooth[key]["worst"]
            entry[f"hard_{key}"] = hard[key]["worst"]
        s, h = entry["smooth_impact_excess_N"], entry["hard_impact_excess_N"]
        entry["softer"] = ("smooth" if s < h else "hard switch" if h < s else "neither")
        entry["excess_reduction_N"] = h - s
        entry["extra_approach_worst_s"] = smooth["extra_approach_s"]["worst"]
        out.append(entry)
    return out


def TargetResults(runs: list[dict], row: str = DEFAULT_ROW) -> list[dict]:
    """Each target over every smooth run of ``row``: the worst value and whether all keep it."""
    smooth = [r for r in runs if r.get("row") == row and r.get("controller") == "smooth"]
    out = []
    for t in TARGETS:
        values = [Finite(r.get(t.key)) for r in smooth]
        finite = [v for v in values if not math.isnan(v)]
        out.append({"target": t.label, "key": t.key, "op": t.op, "goal": t.goal,
                    "worst": max(finite) if finite else math.nan, "runs": len(values),
                    "met": bool(smooth) and all(t.IsMet(v) for v in values)})
    return out


def _f(x, digits: int) -> str:
    x = Finite(x)
    return "—" if math.isnan(x) else f"{x:.{digits}f}"


def _Stat(cell: dict, key: str, digits: int) -> str:
    s = cell.get(key) or {}
    return (f"{_f(s.get('mean'), digits)} ± {_f(s.get('sd'), digits)} "
            f"({_f(s.get('worst'), digits)})")


def ImpactMarkdown(results: dict, command: str) -> str:
    """The study's report (benchmarks/impact.md)."""
    out = ["# The touch-down, under a fair test: the smooth transition against a hard switch",
           "", f"Generated by `{command}` (grinding.evaluation.impact_study). "
           + (__doc__.split("\n\n")[1].replace("\n", " ")), "", "Rows:", ""]
    out += [f"- **{r['label']}** (`{r['scenario']}`"
            + (", " + ", ".join(f"`{s}`" for s in r["sets"]) if r["sets"] else "")
            + f"): {r['what']}." for r in results["rows"]]
    runs = results["runs"]
    seeds = sorted({r.get("seed") for r in runs if r.get("seed") is not None})
    out += ["", f"Each cell: {len(seeds)} seeds; mean ± sd (worst seed). Metrics "
            "(grinding.evaluation.metrics.ImpactMetrics): the disc's speed along the wall's "
            "normal as it touches; the largest true force less F_d within "
            f"{results['impact_window_s']:g} s of the first true contact, and the integral of "
            "its positive part; how often the contact was lost in the touch-down (to the "
            "ramp's end); the ramp's lead (the first contact less the time F_d rose above "
            "F_0: positive when the ramp began in free space); the approach time (to the "
            "first contact) and, for the smooth transition, its excess over the hard switch's "
            "of the same seed.", ""]
    failed = [r for r in runs if r.get("error")]
    if failed:
        out += [f"{len(failed)} of {len(runs)} runs failed to run and count as missing: "
                + "; ".join(f"{r['point']}: {r['error']}" for r in failed[:5]), ""]
    out += ["## Which touches down softer (worst seed)", "",
            "| row | approach [mm/s] | D_wall noise [mm] | excess, smooth [N] | excess, hard "
            "switch [N] | softer | by [N] | contact speed, smooth / hard [mm/s] | extra "
            "approach time, worst [s] |", "|---|---|---|---|---|---|---|---|---|"]
    for c in results["comparison"]:
        out.append(
            f"| {c['row']} | {c['approach_speed_mm_s']:g} | {c['noise_mm']:g} | "
            f"{_f(c['smooth_impact_excess_N'], 1)} | {_f(c['hard_impact_excess_N'], 1)} | "
            f"{c['softer']} | {_f(abs(Finite(c['excess_reduction_N'])), 1)} | "
            f"{_f(c['smooth_contact_speed_mm_s'], 1)} / {_f(c['hard_contact_speed_mm_s'], 1)} "
            f"| {_f(c['extra_approach_worst_s'], 2)} |")
    out += ["", f"## The default's targets (every smooth run of the `{DEFAULT_ROW}` row)", "",
            "| target | bound | worst | runs | met |", "|---|---|---|---|---|"]
    for t in results["targets"]:
        out.append(f"| {t['target']} | {t['op']} {t['goal']:g} | {_f(t['worst'], 2)} | "
                   f"{t['runs']} | {'yes' if t['met'] else 'no'} |")
    out += ["", "## Every cell", "",
            "| row | controller | approach [mm/s] | noise [mm] | "
            + " | ".join(f"{label} [{unit}]" if unit else label for _, label, unit, _ in METRICS)
            + " | extra approach [s] |", "|---|---|---|---|" + "---|" * (len(METRICS) + 1)]
    for c in results["cells"]:
        extra = _Stat(c, "extra_approach_s", 2) if "extra_approach_s" in c else "—"
        out.append(f"| {c['row']} | {c['controller']} | {c['approach_speed_mm_s']:g} | "
                   f"{c['noise_mm']:g} | "
                   + " | ".join(_Stat(c, key, d) for key, _, _, d in METRICS)
                   + f" | {extra} |")
    return "\n".join(out) + "\n"


def _Signless(x: float) -> str:
    """``x`` to 0.1, without the sign of a negative zero."""
    text = f"{Finite(x):.1f}"
    return "0.0" if text == "-0.0" else text


def Claim(results: dict, report: str = "benchmarks/impact.md") -> str:
    """The paper's claim under the study, in one paragraph of figures from ``results``.

    The README and docs/paper.md quote it verbatim (tests/system/test_readme.py
    compares them with this text of the committed impact.json); ``report`` is
    the link to the study's report from the page that quotes it.
    """
    comparison = results["comparison"]
    seeds = len({r.get("seed") for r in results["runs"] if r.get("seed") is not None})
    speeds = sorted({c["approach_speed_mm_s"] for c in comparison})
    noises = sorted({c["noise_mm"] for c in comparison})

    def Of(row: str) -> list[dict]:
        return [c for c in comparison if c["row"] == row]

    printed, default = Of(ROWS[0].label), Of(DEFAULT_ROW)
    harder = [c for c in printed if c["softer"] == "hard switch"]
    worst = min(harder, key=lambda c: Finite(c["excess_reduction_N"]), default=None)
    hardest = max(default, key=lambda c: Finite(c["hard_impact_excess_N"]))
    targets = {t["key"]: t for t in results["targets"]}
    met = all(t["met"] for t in results["targets"])
    return (
        f"**The paper's claim under a fair test** ([{Path(report).name}]({report})): at "
        f"{', '.join(f'{v:g}' for v in speeds)} mm/s, D_wall noises of "
        f"{' and '.join(f'{n:g}' for n in noises)} mm, {seeds} seed{'s' if seeds != 1 else ''} "
        f"each, the two controllers of a row share the path, the speed, the seeds, the row's "
        f"force law and the felt contact (the filtered F/T force crossing the same threshold, "
        f"where the hard switch's S_f steps to 1); they differ in the transition and, as "
        f"printed, in what starts F_d's ramp. As printed (`PaperAsPrinted`), each ramps from "
        f"its own S_f reaching 1: the smooth transition's where the measured D_wall reaches "
        f"D_final (Eq. 9), the hard switch's at its switch; the smooth transition touches down "
        f"harder than the hard switch "
        f"in {len(harder)} of {len(printed)} cells"
        + (f", by up to {abs(Finite(worst['excess_reduction_N'])):.1f} N (an excess over F_d "
           f"of {Finite(worst['smooth_impact_excess_N']):.1f} N against "
           f"{Finite(worst['hard_impact_excess_N']):.1f} N at "
           f"{worst['approach_speed_mm_s']:g} mm/s and {worst['noise_mm']:g} mm)"
           if harder else "")
        + (": the distance's noise latches t_impact before the disc touches, and F_d ramps "
           "in free space" if harder else "")
        + ". The default "
        f"transition (D_wall fused with the kinematics, the approach scheduled to a creep) "
        f"ramps F_d from the felt contact, as the hard switch does, and meets the wall at "
        f"{targets['contact_speed_mm_s']['worst']:.1f} mm/s at most and "
        f"{_Signless(targets['impact_excess_N']['worst'])} N over F_d at most, at every speed, "
        f"noise and seed, against the hard switch's "
        f"{Finite(hardest['hard_impact_excess_N']):.1f} N at "
        f"{hardest['approach_speed_mm_s']:g} mm/s; it costs "
        f"{targets['extra_approach_s']['worst']:.2f} s of approach time at most. "
        + ("Every target of the default is met." if met else
           "Not every target of the default is met: " + "; ".join(
               f"{t['target']} {t['op']} {t['goal']:g} (worst {_f(t['worst'], 2)})"
               for t in results["targets"] if not t["met"]) + "."))


def ImpactFigure(results: dict, path: Path) -> None:
    """The worst-seed excess and contact speed against approach speed, per row and controller."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9.0, 3.8), dpi=90)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    styles = {"smooth": "-", "hard-switch": "--"}
    colors = dict(zip([r["label"] for r in results["rows"]],
                      ("tab:red", "tab:gray", "tab:blue"), strict=False))
    for (key, title), ax in zip((("impact_excess_N", "excess over F_d, worst seed [N]"),
                                 ("contact_speed_mm_s", "contact speed, worst seed [mm/s]")),
                                axes, strict=True):
        for row in results["rows"]:
            for controller in CONTROLLERS:
                cells = sorted((c for c in results["cells"] if c["row"] == row["label"]
                                and c["controller"] == controller),
                               key=lambda c: c["approach_speed_mm_s"])
                # The worst of both noise levels per speed.
                speeds = sorted({c["approach_speed_mm_s"] for c in cells})
                worst = [max((Finite(c[key]["worst"]) for c in cells
                              if c["approach_speed_mm_s"] == v), default=math.nan)
                         for v in speeds]
                ax.plot(speeds, worst, styles[controller], marker="o",
                        color=colors.get(row["label"]),
                        label=f"{row['label']}, {controller}")
        ax.set_xscale("log")
        ax.set_xlabel("approach speed [mm/s]")
        ax.set_title(title, fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    for target in TARGETS[:2]:
        ax = axes[0] if target.key == "impact_excess_N" else axes[1]
        ax.axhline(target.goal, color="black", linewidth=0.8, linestyle=":",
                   label=f"target {target.goal:g}")
    axes[1].legend(fontsize=6, loc="upper left")
    fig.tight_layout()
    fig.savefig(path)


def WriteImpact(results: dict, out_dir: Path, command: str) -> None:
    """Writes impact.md, impact.json and impact.png into ``out_dir``, each atomically."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    WriteStrictJson(out_dir / "impact.json", results)
    WriteText(out_dir / "impact.md", ImpactMarkdown(results, command))
    with AtomicPath(out_dir / "impact.png") as tmp:
        ImpactFigure(results, tmp)
