"""Faults injected into a run, and what the safety supervisor does about them.

What it shows: ``grinding.cell.faults`` describes faults where they happen
on the real cell (F/T spikes, dropout and drift, NaN in a measurement, a
displaced or holed wall, a stalled spindle, delayed commands, a lost marker,
a wrong camera calibration); ``ParseFault`` reads the ``grinding-sim
--fault`` syntax, ``CheckFaults`` checks them against the run, and
``RunScenario(..., faults=...)`` (``BuildClosedLoop``) adds the fault layers
between the station and the controller, in the cell, or in the controller's
model. The controller's last block, ``SafetySupervisor``, records each trip
(reason, the mode it led to, time) and acts on it: hold, retract, or
re-approach; after a hold or retract the run ends ``safety.stop_after_s``
later with the safe state in the log.

The defaults inject two faults during the approach of ``Short``:

- ``ft_spikes`` from 0.5 s to 1.5 s: single-sample F/T outliers of +-500 N.
  The supervisor's overforce check takes the median of the last three ticks,
  so a lone spike never trips it, and the laws see the filtered force: no
  trip is expected.
- ``measurement_nan`` at 2 s on q: NaN joint positions for 0.1 s. The
  supervisor trips ``non_finite`` on that tick and holds the arm (its last
  valid position, zero additive torque); the laws see the last finite value
  through their guard, so no NaN reaches a command.

It prints the faults, the peak raw F/T normal force against the true
contact force (the spikes are in the measurement only), each trip, the final
mode, whether every command sent was finite and when the run ended. Other
faults: ``--fault KIND[:param=value,...]`` (repeatable; the kinds and their
defaults are in ``grinding/cell/faults.py``).

Run::

    .venv/bin/python examples/inject_faults.py [--duration 4] [--fault wall_bump:start_s=8]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from grinding import LoadScenario, RunScenario
from grinding.cell.faults import CheckFaults, ParseFault

DEFAULT_FAULTS = ("ft_spikes:start_s=0.5,duration_s=1.0",
                  "measurement_nan:start_s=2.0,signal=q")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario-name", default="Short")
    parser.add_argument("--duration", type=float, default=4.0, help="simulated time [s]")
    parser.add_argument("--fault", action="append", metavar="KIND[:param=value,...]",
                        help="a fault to inject (repeatable; default: "
                        f"{' and '.join(DEFAULT_FAULTS)})")
    args = parser.parse_args(argv)

    scenario = LoadScenario(name=args.scenario_name)
    faults = [ParseFault(text) for text in (args.fault or DEFAULT_FAULTS)]
    CheckFaults(faults, scenario, distance="geometric")
    for fault in faults:
        print(f"fault: {fault.Describe()}")
    metrics, log = RunScenario(scenario, faults=faults, duration_s=args.duration,
                               replay=False, figures=False, progress=False)
    # The run's log (MakeLog): F_raw is the controller's F_normal, F_contact the truth's.
    if "F_raw" in log and "F_contact" in log:
        print(f"peak |raw F/T normal force| {np.nanmax(np.abs(log['F_raw'])):.1f} N "
              f"(true contact force peak {np.nanmax(np.abs(log['F_contact'])):.1f} N)")
    trips = metrics.get("safety_trips") or []
    if not trips:
        print("supervisor: no trip")
    for trip in trips:
        print(f"supervisor: trip '{trip['reason']}' at {trip['time_s']:.3f} s -> {trip['mode']}")
    print(f"final mode: {metrics.get('safety_mode_final')}; every command sent finite: "
          f"{metrics.get('commands_finite')}; run ended at {metrics['sim_time_s']:.3f} s "
          f"of {args.duration:g} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
