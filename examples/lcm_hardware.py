"""The same controller over LCM, against a simulated KUKA controller (KRC), as on a real arm.

What it shows: with ``hardware.interface: lcm``, ``MakeStation`` returns the
LCM interface station (``grinding.diagrams.lcm_station``) with the simulated
cell's controller-facing ports, so the controller diagram (``MakeController``)
runs unchanged; its clock is the arm's status messages
(``grinding.diagrams.lcm_loop.LcmControllerLoop``: each ``lcmt_iiwa_status``
answered by the command computed from it). By default this script runs the
whole hardware chain in one process, without hardware
(``grinding.evaluation.hardware_runs.RunHardwareLoopback``):

    controller -> LCM (memq://, in-process) -> the FRI bridge's core ->
    FRI 1.x UDP on 127.0.0.1 -> a simulated KRC (the simulated cell) -> back

and prints the chain's figures (statuses heard, commands sent, the bridge's
replies and lost packets, its reply latency, the KRC's cycles) and the
contact force the simulated cell felt. The run is deterministic: the
simulated KRC steps in lockstep with the bridge's answers.

On a real LWR 4+, run the bridge next to the KRC (this PC at 192.168.0.100,
the KRC at 192.168.0.20, FRI on UDP port 49938)::

    .venv/bin/grinding-fri-bridge --host 192.168.0.100 --krc-address 192.168.0.20 \\
        --port 49938 --lcm-url "udpm://239.255.76.67:7667?ttl=0"

and beside it this script with ``--arm`` on the same LCM URL (it then runs
``RunOnLcm``, exactly what ``grinding-sim --set hardware.interface=lcm``
runs: it waits for the bridge's status messages and commands the arm until
the path's end; the outputs go to ``--out``)::

    .venv/bin/python examples/lcm_hardware.py --arm \\
        --lcm-url "udpm://239.255.76.67:7667?ttl=0" --out runs/arm

``grinding-fri-bridge --check 10`` first checks the link without commanding.

Run (the loopback)::

    .venv/bin/python examples/lcm_hardware.py [--duration 2] [--controller smooth]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from grinding import LoadScenario
from grinding.config import ScenarioError
from grinding.diagrams.controller import CONTROLLERS
from grinding.evaluation.hardware_runs import RunHardwareLoopback, RunOnLcm


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario-name", default="Short")
    parser.add_argument("--duration", type=float, default=2.0,
                        help="controller time [s] (the loopback; default 2)")
    parser.add_argument("--controller", choices=tuple(CONTROLLERS), default="smooth")
    parser.add_argument("--arm", action="store_true",
                        help="command a real arm through a grinding-fri-bridge on --lcm-url")
    parser.add_argument("--lcm-url", default=None, help="LCM URL (default: hardware.lcm_url)")
    parser.add_argument("--out", default=None, help="output folder (--arm)")
    args = parser.parse_args(argv)

    overrides = ["hardware.interface=lcm"]
    if args.lcm_url is not None:
        overrides.append(f"hardware.lcm_url={args.lcm_url}")
    try:
        scenario = LoadScenario(name=args.scenario_name, overrides=overrides)
        if args.arm:
            metrics, _ = RunOnLcm(scenario, args.out, controller=args.controller)
            print(f"completed: {metrics['completed']}; failure: {metrics.get('failure')}")
            return 0 if metrics["completed"] else 1
    except ScenarioError as e:
        print(f"lcm_hardware.py: {e}", file=sys.stderr)
        return 2

    print(f"LCM {scenario.hardware.lcm_url}, FRI cycle {scenario.hardware.fri_cycle_s * 1e3:g} "
          f"ms, controller '{args.controller}' at {scenario.control.rate_hz:g} Hz")
    metrics, log = RunHardwareLoopback(scenario, None, replay=False, figures=False,
                                       progress=False, duration_s=args.duration,
                                       controller=args.controller)
    print(f"controller: {metrics['controller_statuses']} statuses heard, "
          f"{metrics['controller_commands']} commands sent, tick p50 "
          f"{metrics['controller_tick_p50_s'] * 1e3:.2f} ms")
    print(f"bridge: {metrics['bridge_replies']} replies, {metrics['bridge_lost_packets']} lost "
          f"packets, reply latency p50 {metrics['bridge_reply_latency_p50_s'] * 1e3:.2f} ms / "
          f"p99 {metrics['bridge_reply_latency_p99_s'] * 1e3:.2f} ms, final state "
          f"{metrics['bridge_final_state']}")
    print(f"simulated KRC: {metrics['krc_cycles']} FRI cycles, {metrics['krc_misses']} missed")
    if "F_contact" in log:
        print(f"contact force (the simulated cell's truth): max "
              f"{np.nanmax(log['F_contact']):.2f} N; F_d at the end {log['F_d'][-1]:.2f} N")
    print(f"completed: {metrics['completed']} ({metrics.get('failure') or 'the path was run'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
