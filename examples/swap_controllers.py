"""The four controllers on one station: the paper's smooth transition and three baselines.

What it shows: every controller diagram exports the same ports
(``grinding.diagrams.controller.CONTROLLERS``: "smooth", the paper's Figure 2;
"hard-switch", hybrid position/force control whose selection flips at the
felt contact; "impedance", constant-gain Cartesian impedance with a setpoint
behind the wall; "admittance", admittance over a position-controlled arm), so
the same simulated cell runs each one unchanged: ``RunScenario(scenario,
controller=NAME)`` builds the closed loop with that controller
(``BuildClosedLoop``), runs it and computes the metrics. One line per
controller: the largest contact force, the touch-down overshoot, the
force and path errors while grinding, and whether the path was completed.

By default each run is the whole ``Short`` path (about 11 s simulated, a few
seconds each); a ``--duration`` shorter than the path leaves the grinding
metrics undefined ("-") and the run not completed.

Run::

    .venv/bin/python examples/swap_controllers.py [--duration S] [--controllers smooth impedance]
"""

from __future__ import annotations

import argparse
import math
import sys

from grinding import LoadScenario, RunScenario
from grinding.diagrams.controller import CONTROLLERS

COLUMNS = (("contact_force_max_N", "F_max_N"), ("impact_overshoot_N", "overshoot_N"),
           ("force_error_rms_N", "F_err_rms_N"), ("path_error_rms_mm", "path_rms_mm"))


def _Cell(value) -> str:
    return f"{value:.2f}" if isinstance(value, float) and math.isfinite(value) else "-"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario-name", default="Short")
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated time per run [s] (default: the whole path)")
    parser.add_argument("--controllers", nargs="+", choices=tuple(CONTROLLERS),
                        default=list(CONTROLLERS))
    args = parser.parse_args(argv)

    scenario = LoadScenario(name=args.scenario_name)
    print(f"{'controller':<12}" + "".join(f"{title:>13}" for _, title in COLUMNS)
          + "  completed  (why not)")
    for name in args.controllers:
        metrics, _ = RunScenario(scenario, controller=name, duration_s=args.duration,
                                 replay=False, figures=False, progress=False)
        why = metrics.get("failure") or metrics.get("safety_stop") or ""
        print(f"{name:<12}" + "".join(f"{_Cell(metrics.get(key)):>13}" for key, _ in COLUMNS)
              + f"  {str(metrics['completed']):<9}  {why}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
