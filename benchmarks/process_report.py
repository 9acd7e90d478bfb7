"""The process study's report: ``benchmarks/process.md``, its two plots, and what they say.

    grinding-sweep benchmarks/process.yaml --out runs/process --workers 2
    python benchmarks/process_report.py runs/process     # writes into benchmarks/
    python benchmarks/process_report.py --smoke          # a made-up study of two points, into
                                                         # a temporary folder (the CI's check)

Reads the study's ``results.csv`` (every point's metrics) and each point's
``log.npz`` (its removal map), and writes ``process.md`` (the table of
grinding-sweep's report, the plots, the findings), ``process_uniformity.png``
(uniformity against step-over) and ``process_removal_rate.png`` (removal rate
against force and path speed) beside this script (or into ``--out``).

The removal metrics are recomputed from each point's map (``MapMetrics``),
with the uniformity and coverage away from the passes' ends beside them.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from grinding.cell.removal import RemovalGrid
from grinding.config import LoadScenario
from grinding.config.outputs import AtomicPath, WriteText
from grinding.evaluation.removal_map import COVERAGE_SHARE, IntendedRegion, RemovalMetrics
from grinding.evaluation.studies import Finite, LoadSweepSpec, ReadResultsCsv, ReportMarkdown

HERE = Path(__file__).resolve().parent
SPEC = HERE / "process.yaml"
FORCE, SPEED, STEP = "task.force_N", "task.v_max_m_per_s", "task.raster.step_over_m"
COLUMNS = ("step_over_diameters", "removal_rate_mm3_per_s", "removal_depth_mean_um",
           "removal_depth_max_um", "removal_uniformity_interior",
           "removal_coverage_interior", "force_error_rms_N", "force_error_max_N",
           "path_error_rms_mm", "sim_time_s")


def MapMetrics(folder: Path) -> dict:
    """A point's removal metrics recomputed from its map, and those away from the passes' ends.

    The intended region is computed anew (``IntendedRegion`` of the point's
    scenario, on its map's grid), so the report follows the definition of
    grinding.evaluation.removal_map whatever the runs were made with. Away from
    the passes' ends: the region less a disc radius at either end of the
    passes (no touch-down, no turnaround), which is what the step-over alone
    decides: ``removal_uniformity_interior`` and ``removal_coverage_interior``.
    """
    path = folder / "log.npz"
    if not path.is_file():
        return {}
    log = dict(np.load(path))
    s = LoadScenario(folder / "scenario.yaml")
    grid = RemovalGrid.FromArrays(log, log["removal_depth_m"].shape)
    log["removal_region"] = IntendedRegion(s, grid)
    out = RemovalMetrics(log)
    r, raster = s.tool.disc_diameter_m / 2, s.task.raster
    x, _ = grid.Centres()
    inner = (x >= raster.origin_m[0] + r) & (x <= raster.origin_m[0] + raster.size_m[0] - r)
    d = log["removal_depth_m"][log["removal_region"] & inner[None, :]]
    if d.size and d.mean() > 0:
        out["removal_uniformity_interior"] = float(d.std() / d.mean())
        out["removal_coverage_interior"] = float(np.mean(d >= COVERAGE_SHARE * d.mean()))
    # Where the intended region's deepest cell lies, in the patch (from its corner).
    depth = np.where(log["removal_region"], log["removal_depth_m"], -np.inf)
    row, col = np.unravel_index(int(np.argmax(depth)), depth.shape)
    _, y = grid.Centres()
    out["removal_max_x_mm"] = 1000 * float(x[col] - raster.origin_m[0])
    out["removal_max_y_mm"] = 1000 * float(y[row] - raster.origin_m[1])
    out["removal_max_at_pass_end"] = bool(not inner[col])
    return out


def _Figure(size=(8.0, 5.0)):
    fig = Figure(figsize=size, dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _Styles(values):
    colours = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")
    return {v: colours[i % len(colours)] for i, v in enumerate(sorted(values))}


def UniformityPlot(rows: list[dict], path: Path) -> None:
    """Uniformity (std / mean) against step-over / diameter: a line per force and speed."""
    fig = _Figure((9.0, 5.0))
    axes = fig.subplots(1, 2, sharey=True)
    colours = _Styles({r[SPEED] for r in rows})
    markers = dict(zip(sorted({r[FORCE] for r in rows}), "os^D", strict=False))
    for ax, key, title in ((axes[0], "removal_uniformity", "over the intended region"),
                           (axes[1], "removal_uniformity_interior",
                            "away from the passes' ends")):
        for force in sorted(markers):
            for speed in sorted(colours):
                line = sorted((r for r in rows if r[FORCE] == force and r[SPEED] == speed
                               and math.isfinite(Finite(r.get(key)))),
                              key=lambda r: r["step_over_diameters"])
                if line:
                    ax.plot([r["step_over_diameters"] for r in line], [r[key] for r in line],
                            color=colours[speed], marker=markers[force], linewidth=1.0,
                            label=f"{force:g} N, {1000 * speed:g} mm/s")
        ax.set_title(title, fontsize="small")
        ax.set_xlabel("step-over / disc diameter [-]")
        ax.grid(True, alpha=0.4)
    axes[0].set_ylabel("removal uniformity: depth std / mean [-]")
    axes[1].legend(fontsize="x-small", ncol=1, loc="upper left")
    fig.suptitle("Uniformity of the ground depth against step-over")
    fig.savefig(path)


def RemovalRatePlot(rows: list[dict], path: Path, model_mm3_per_s_per_N: float) -> None:
    """Removal rate against force, a line per path speed (markers: step-over), and the model."""
    fig = _Figure()
    ax = fig.subplots()
    colours = _Styles({r[SPEED] for r in rows})
    markers = dict(zip(sorted({r["step_over_diameters"] for r in rows}), "os^D", strict=False))
    for speed in sorted(colours):
        for step in sorted(markers):
            line = sorted((r for r in rows if r[SPEED] == speed
                           and r["step_over_diameters"] == step
                           and math.isfinite(Finite(r.get("removal_rate_mm3_per_s")))),
                          key=lambda r: r[FORCE])
            if line:
                ax.plot([r[FORCE] for r in line], [r["removal_rate_mm3_per_s"] for r in line],
                        color=colours[speed], marker=markers[step], linewidth=0.8,
                        label=f"{1000 * speed:g} mm/s, step-over {step:g} D")
    forces = np.array(sorted({r[FORCE] for r in rows}), float)
    ax.plot(forces, model_mm3_per_s_per_N * forces, color="black", linestyle="--",
            label="c F (2/3 R) w / e_c (even pressure)")
    ax.set_xlabel("normal force F [N]")
    ax.set_ylabel("removal rate [mm$^3$/s]")
    ax.grid(True, alpha=0.4)
    ax.legend(fontsize="x-small", ncol=2)
    ax.set_title("Removal rate against force and path speed")
    fig.savefig(path)


def SmokeStudy(folder: Path) -> Path:
    """A made-up study of two points (the paper's force and speed, step-overs of a
    quarter and half a diameter), each with an even map of 1 um over its patch:
    what ``--smoke`` reports on. Returns its folder."""
    from grinding.cell.removal import RemovalGridFor
    from grinding.config import WriteScenario
    from grinding.evaluation.studies import WriteResultsCsv

    spec = LoadSweepSpec(SPEC)
    base = LoadScenario(name=spec.scenario_name, overrides=spec.set)
    rows = []
    for k, fraction in enumerate((0.25, 0.5)):
        step = fraction * base.tool.disc_diameter_m
        s = LoadScenario(name=spec.scenario_name, overrides=[*spec.set, f"{STEP}={step}"])
        point = folder / f"point{k}"
        point.mkdir(parents=True)
        WriteScenario(point / "scenario.yaml", s, spec.scenario_name)
        grid = RemovalGridFor(s)
        x, y = grid.Centres()
        depth = np.full((y.size, x.size), 1e-6)
        t = np.linspace(0.0, 10.0, 11)
        np.savez(point / "log.npz", removal_depth_m=depth, **grid.Arrays(), t=t,
                 process_power_W=np.ones(t.size), F_contact=np.full(t.size, 80.0),
                 removal_outside_m3=np.array(0.0), removal_estimated=np.array(False))
        rows.append({"point": point.name, FORCE: s.task.force_N, SPEED: s.task.v_max_m_per_s,
                     STEP: step, "exit_code": 0, "completed": True, "force_error_rms_N": 1.0,
                     "path_error_max_mm": 1.0, "removal_rate_mm3_per_s": 1.0})
    WriteResultsCsv(folder / "results.csv", rows)
    return folder


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description="Write benchmarks/process.md from a study's runs.")
    p.add_argument("runs", type=Path, nargs="?", default=None,
                   help="the study's folder (grinding-sweep --out)")
    p.add_argument("--out", type=Path, default=None, help="where to write (default benchmarks/)")
    p.add_argument("--smoke", action="store_true",
                   help="a made-up study of two points, reported into a temporary folder: the "
                   "CI's check that the script runs")
    args = p.parse_args(argv)
    if args.smoke:
        import tempfile

        folder = Path(tempfile.mkdtemp(prefix="process-report-smoke-"))
        args.runs, args.out = SmokeStudy(folder / "runs"), args.out or folder / "report"
    if args.runs is None:
        p.error("the study's folder is needed (or --smoke)")
    args.out = args.out or HERE
    spec = LoadSweepSpec(SPEC)
    rows = ReadResultsCsv(args.runs / "results.csv")
    s = LoadScenario(name=spec.scenario_name, overrides=spec.set)
    D = s.tool.disc_diameter_m
    for r in rows:
        r["step_over_diameters"] = round(r[STEP] / D, 3)
        r.update(MapMetrics(args.runs / r["point"]))
    c, w = s.tool.tangential_force_coefficient, s.tool.spindle_rpm * 2 * math.pi / 60
    model = c * (D / 3) * w / s.wall.specific_grinding_energy_J_per_mm3  # mm^3/s per N
    args.out.mkdir(parents=True, exist_ok=True)
    with AtomicPath(args.out / "process_uniformity.png") as tmp:
        UniformityPlot(rows, tmp)
    with AtomicPath(args.out / "process_removal_rate.png") as tmp:
        RemovalRatePlot(rows, tmp, model)
    command = ("grinding-sweep benchmarks/process.yaml --out runs/process --workers 2; "
               "python benchmarks/process_report.py runs/process")
    table = ReportMarkdown(spec, rows, command, [*spec.columns, *COLUMNS])
    text = [table, "![uniformity against step-over](process_uniformity.png)", "",
            "![removal rate against force and speed](process_removal_rate.png)", "",
            *Findings(rows, model, spec, s)]
    WriteText(args.out / "process.md", "\n".join(text) + "\n")
    print(f"wrote {args.out / 'process.md'} and its two plots ({len(rows)} points)")
    return 0


def Findings(rows: list[dict], model: float, spec, scenario) -> list[str]:
    """What the study says, from the rows (every number computed, not typed in).

    "The paper's settings" are ``scenario``'s force and path speed (the
    study's base scenario, Paper: 80 N, 15 mm/s).
    """
    ran = [r for r in rows if r.get("exit_code") in (0, 1)]
    if not ran:
        return ["No point ran."]

    def at(force, speed, step):
        return next((r for r in ran if r[FORCE] == force and r[SPEED] == speed
                     and r["step_over_diameters"] == step), None)

    def num(r, key):
        return Finite(r.get(key)) if r is not None else math.nan

    bounds = spec.bounds
    u_max = bounds["removal_uniformity"]["max"]
    c_min = bounds["removal_coverage_fraction"]["min"]
    steps = sorted({r["step_over_diameters"] for r in ran})
    forces = sorted({r[FORCE] for r in ran})
    speeds = sorted({r[SPEED] for r in ran})
    v_mean = (scenario.tool.spindle_rpm * 2 * math.pi / 60) * scenario.tool.disc_diameter_m / 3
    F0, V0 = scenario.task.force_N, scenario.task.v_max_m_per_s
    settings = f"{F0:g} N, {1000 * V0:g} mm/s"
    out = ["## What the study says", ""]
    # Step-over, at the paper's force and speed.
    paper = {step: at(F0, V0, step) for step in steps}
    even = [step for step in steps if num(paper[step], "removal_uniformity") <= u_max
            and num(paper[step], "removal_coverage_fraction") >= c_min]
    cells = "; ".join(
        f"{step:g} D: {num(r, 'removal_uniformity'):.2f} "
        f"({num(r, 'removal_uniformity_interior'):.2f} away from the passes' ends), "
        f"coverage {100 * num(r, 'removal_coverage_fraction'):.1f} %"
        for step, r in paper.items() if r is not None)
    time = {step: num(r, "sim_time_s") for step, r in paper.items()}
    out.append(f"- **Step-over.** At the paper's settings ({settings}) the uniformity "
               f"(depth std / mean over the patch) is {cells}. "
               + (f"Step-overs up to {max(even):g} D meet the bounds (uniformity <= {u_max:g},"
                  f" coverage >= {100 * c_min:g} %); " if even else "No step-over meets the "
                  "bounds; ")
               + (f"the widest, {max(steps):g} D, does not (uniformity "
                  f"{num(paper[max(steps)], 'removal_uniformity'):.2f}, coverage "
                  f"{100 * num(paper[max(steps)], 'removal_coverage_fraction'):.1f} %: a "
                  "shallower band between the passes). " if max(steps) not in even else "")
               + (f"Take {max(even):g} D: uniformity "
                  f"{num(paper[max(even)], 'removal_uniformity'):.2f} against "
                  f"{num(paper[min(steps)], 'removal_uniformity'):.2f} at {min(steps):g} D, in "
                  f"{time[max(even)]:.0f} s instead of {time[min(steps)]:.0f} s "
                  "(the run, approach included)." if even and len(even) > 1 else ""))
    # Force: the removal rate.
    rates = np.array([[r[FORCE], num(r, "removal_rate_mm3_per_s")] for r in ran])
    rates = rates[np.isfinite(rates[:, 1])]
    slope = float(np.sum(rates[:, 0] * rates[:, 1]) / np.sum(rates[:, 0] ** 2))
    spread = float(np.max(np.abs(rates[:, 1] / (slope * rates[:, 0]) - 1.0)))
    out.append(f"- **Force sets the removal rate:** {slope:.2f} mm^3/s per newton of normal "
               f"force (every point within {100 * spread:.0f} % of it; the evenly pressed "
               f"disc's drag gives {model:.2f}), {slope * F0:.0f} mm^3/s at {F0:g} N, "
               "whatever the path speed: the grinding power is c F times the sliding speed "
               f"at 2/3 of the disc's radius ({v_mean:.0f} m/s for an even pressure), "
               "against which the path's few mm/s count for nothing.")
    # Speed: depth and time; the controller's errors.
    slow, fast = (at(F0, speeds[0], min(steps)), at(F0, speeds[-1], min(steps)))
    if slow is not None and fast is not None:
        out.append(
            f"- **Speed sets the depth and the time:** the depth of a pass goes as F / V; at "
            f"{F0:g} N and {min(steps):g} D, {1000 * speeds[0]:g} mm/s grinds "
            f"{num(slow, 'removal_depth_mean_um'):.0f} um on average in "
            f"{num(slow, 'sim_time_s'):.0f} s, {1000 * speeds[-1]:g} mm/s "
            f"{num(fast, 'removal_depth_mean_um'):.0f} um in {num(fast, 'sim_time_s'):.0f} s. "
            f"The faster path costs tracking: the path error reaches "
            f"{num(fast, 'path_error_max_mm'):.1f} mm (bound 5 mm) against "
            f"{num(slow, 'path_error_max_mm'):.1f} mm.")
    # The force's limit on this patch.
    for force in forces[::-1]:
        group = [r for r in ran if r[FORCE] == force]
        stopped = [r for r in group if r.get("completed") is not True]
        if stopped:
            reasons = sorted({str(r.get("safety_stop") or r.get("failure")) for r in stopped})
            out.append(f"- **{force:g} N:** {len(stopped)} of {len(group)} runs did not "
                       f"complete ({', '.join(reasons)}); see their rows.")
    # Where the map is uneven whatever the step-over (computed from the map).
    r = paper.get(min(steps))
    if r is not None:
        whole, inner = num(r, "removal_uniformity"), num(r, "removal_uniformity_interior")
        where = ("within a disc radius of a pass's end" if r.get("removal_max_at_pass_end")
                 else "away from the passes' ends")
        text = (f"- **Where the map is uneven:** at {settings} and {min(steps):g} D the "
                f"uniformity is {inner:.2f} away from the passes' ends (a disc radius from "
                f"either end) against {whole:.2f} over the whole patch. The deepest cell "
                f"({num(r, 'removal_depth_max_um'):.0f} um against a mean of "
                f"{num(r, 'removal_depth_mean_um'):.0f} um) lies {where}, "
                f"{num(r, 'removal_max_x_mm'):.0f} mm along and "
                f"{num(r, 'removal_max_y_mm'):.0f} mm across the patch from its corner.")
        text += " " + EndsVerdict(whole, inner)
        out.append(text)
    return out


def EndsVerdict(whole: float, inner: float) -> str:
    """What the passes' ends do to the map: only a uniformity at least 20 % lower away
    from them says they make the difference."""
    if inner < 0.8 * whole:
        return ("The ends (the touch-down's dwell, the turnarounds, the step-over moves "
                "along the patch's edges) make the difference: run the passes a disc "
                "radius beyond the patch, and touch down outside it, to leave only the "
                "step-over's unevenness on it.")
    return ("Away from the ends the map is " + ("as" if inner <= 1.05 * whole else "more")
            + " uneven: the ends do not make the difference here.")


if __name__ == "__main__":
    sys.exit(main())
