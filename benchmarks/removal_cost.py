"""What the material-removal map costs a run: its share of the wall time (target: 10 % at most).

    python benchmarks/removal_cost.py                  # the Paper run, twice each way
    python benchmarks/removal_cost.py --scenario-name Short --repeats 1 --duration 8
    python benchmarks/removal_cost.py --smoke          # Short for 0.5 s, once each (CI)

Two measurements of the default scenario's closed loop as ``grinding-sim``
runs it (camera off, RunScenario without figures or replay):

1. Inside one run with the map on: the time spent in MaterialRemoval's
   update callbacks (each timed with perf_counter and thread_time and
   summed) over the run's wall and CPU time. This share is structural: other
   work on the cores slows the callbacks and the run alike.
2. An A/B pair: the same run with ``removal.enabled`` false, alternated
   with the first, ``--repeats`` times each; the fastest of each kept
   (other work only ever slows a run), and their ratio.

The map's other cost, GrindingProcess handing its contact elements on
(the triangles it already took apart for the drag), is in both runs of the
pair and is not counted; it is a few numpy arrays per plant step.
"""

from __future__ import annotations

import argparse
import os
import time

from grinding.cell import removal as removal_module
from grinding.config import LoadScenario, RemovalUpdatePeriod
from grinding.evaluation.run import RunScenario


def _Run(scenario, duration_s):
    """(wall [s], CPU [s], removal's wall [s], removal's CPU [s], updates) of one run."""
    spent = {"wall": 0.0, "cpu": 0.0, "calls": 0}
    original = removal_module.MaterialRemoval._update

    def timed(self, context, discrete_state):
        wall, cpu = time.perf_counter(), time.thread_time()
        original(self, context, discrete_state)
        spent["wall"] += time.perf_counter() - wall
        spent["cpu"] += time.thread_time() - cpu
        spent["calls"] += 1

    removal_module.MaterialRemoval._update = timed
    try:
        wall, cpu = time.perf_counter(), time.process_time()
        RunScenario(scenario, out_dir=None, replay=False, figures=False, progress=False,
                    duration_s=duration_s)
        return (time.perf_counter() - wall, time.process_time() - cpu, spent["wall"],
                spent["cpu"], spent["calls"])
    finally:
        removal_module.MaterialRemoval._update = original


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario-name", default="Paper")
    p.add_argument("--duration", type=float, default=None, help="simulated time [s]")
    p.add_argument("--repeats", type=int, default=2, help="runs of each kind (A/B)")
    p.add_argument("--smoke", action="store_true",
                   help="Short for 0.5 s, once each: the CI's check that the script runs")
    args = p.parse_args(argv)
    if args.smoke:
        args.scenario_name, args.duration, args.repeats = "Short", 0.5, 1
    on = LoadScenario(name=args.scenario_name, overrides=["camera.enabled=false"])
    off = LoadScenario(name=args.scenario_name,
                       overrides=["camera.enabled=false", "removal.enabled=false"])
    print(f"{args.scenario_name}: map of {on.removal.cell_size_m * 1000:g} mm cells, updated "
          f"every {RemovalUpdatePeriod(on) * 1000:g} ms; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    with_map, without = [], []
    for _ in range(args.repeats):
        with_map.append(_Run(on, args.duration))
        without.append(_Run(off, args.duration))
    best = min(with_map)
    wall, cpu, removal_wall, removal_cpu, calls = best
    print(f"1. inside the run with the map (its fastest of {args.repeats}): {calls} updates, "
          f"{removal_wall:.2f} s of {wall:.1f} s wall = {100 * removal_wall / wall:.1f} % "
          f"(CPU: {removal_cpu:.2f} s of {cpu:.1f} s = {100 * removal_cpu / cpu:.1f} %), "
          f"{1000 * removal_cpu / max(calls, 1):.2f} ms CPU per update")
    base = min(without)
    print(f"2. A/B, fastest of {args.repeats} each: {wall:.1f} s with the map, {base[0]:.1f} s "
          f"without: x{wall / base[0]:.3f} wall (CPU x{cpu / base[1]:.3f}); every pair: "
          + ", ".join(f"{a[0]:.1f}/{b[0]:.1f} s" for a, b in zip(with_map, without,
                                                                   strict=True)))
    share = removal_cpu / cpu
    print(f"target: the removal within 10 % of the run's time: {100 * share:.1f} % (CPU) -> "
          + ("met" if share <= 0.10 else "NOT met"))


if __name__ == "__main__":
    main()
