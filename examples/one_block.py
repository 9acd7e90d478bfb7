"""One block of the paper's Figure 2 on its own: inputs fixed with ``FixValue``, simulated.

What it shows: every block of Figure 2 is a Drake system with named ports
that runs without the rest of the controller. Pick one with ``--block``:

- ``force_loop`` (default): ``ForceLoop`` (Eq. 7 and 13), built from the
  scenario's task and gains by ``MakeForceLoop`` (the controller's own
  builder), its four inputs fixed: the impact latched at ``--impact`` s
  (``t_impact``; ``t_contact`` 20 ms before), a filtered normal force of
  ``--force`` N (``F_filtered``) and the tool still (``v_normal`` = 0). It
  prints the reference F_d ramping from F_0 (``TouchForce``: the touch force
  with the approach schedule) to F_final over ``task.ramp_time_s`` (Eq. 13;
  with ``gains.force_ramp_start: contact`` from the touch the felt contact
  dates, never before t_impact) and the command F_cmd (Eq. 7,
  with the matched reference: F_d + K_PF (F_ref - F_filtered)).
- ``trajectory``: the trapezoidal trajectory generator (``TrajectoryGenerator``
  on the scenario's path, ``MakePath``), its optional ``speed_scale`` input
  fixed at ``--speed``: the path's clock runs at that fraction of the planned
  speed. It prints r_d and |r_d_dot|.

A ``Simulator`` advances the block alone (its periodic updates at the control
rate); the outputs are read with ``Eval`` every ``--every`` seconds.

Run::

    .venv/bin/python examples/one_block.py [--block force_loop|trajectory] [--duration 3]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from pydrake.systems.analysis import Simulator

from grinding import LoadScenario
from grinding.config.scenario import TouchForce
from grinding.control.trajectory import MakePath, TrajectoryGenerator
from grinding.diagrams.smooth_controller import MakeForceLoop


def RunForceLoop(scenario, args) -> None:
    block = MakeForceLoop(scenario)
    simulator = Simulator(block)
    context = simulator.get_mutable_context()
    block.GetInputPort("t_impact").FixValue(context, [args.impact])
    block.GetInputPort("t_contact").FixValue(context, [args.impact - 0.02])
    block.GetInputPort("F_filtered").FixValue(context, [args.force])
    block.GetInputPort("v_normal").FixValue(context, [0.0])
    simulator.Initialize()
    task = scenario.task
    start = "t_contact" if scenario.gains.force_ramp_start == "contact" else "t_impact"
    print(f"ForceLoop: F_final {task.force_N:g} N, ramp {task.ramp_time_s:g} s from "
          f"{TouchForce(scenario):g} N (from {start}), K_PF {scenario.gains.K_PF:g}, "
          f"F_filtered fixed at {args.force:g} N, t_impact {args.impact:g} s")
    print(f"{'t_s':>6} {'F_d_N':>8} {'F_cmd_N':>8}")
    for t in np.arange(0.0, args.duration + 1e-9, args.every):
        simulator.AdvanceTo(float(t))
        F_d = block.GetOutputPort("F_d").Eval(context)[0]
        F_cmd = block.GetOutputPort("F_cmd").Eval(context)[0]
        print(f"{t:6.2f} {F_d:8.2f} {F_cmd:8.2f}")


def RunTrajectory(scenario, args) -> None:
    path = MakePath(scenario)
    block = TrajectoryGenerator(path, scenario.control.rate_hz, speed_input=True)
    simulator = Simulator(block)
    context = simulator.get_mutable_context()
    block.GetInputPort("speed_scale").FixValue(context, [args.speed])
    simulator.Initialize()
    print(f"TrajectoryGenerator: {len(path.points)} points, planned duration "
          f"{path.duration:.2f} s, speed_scale fixed at {args.speed:g}")
    print(f"{'t_s':>6} {'r_d_x_m':>9} {'r_d_y_m':>9} {'r_d_z_m':>9} {'speed_mm_s':>11} seg")
    for t in np.arange(0.0, args.duration + 1e-9, args.every):
        simulator.AdvanceTo(float(t))
        r_d = block.GetOutputPort("r_d").Eval(context)
        speed = np.linalg.norm(block.GetOutputPort("r_d_dot").Eval(context)) * 1000.0
        segment = int(block.GetOutputPort("segment").Eval(context)[0])
        print(f"{t:6.2f} {r_d[0]:9.4f} {r_d[1]:9.4f} {r_d[2]:9.4f} {speed:11.3f} {segment:3d}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--block", choices=("force_loop", "trajectory"), default="force_loop")
    parser.add_argument("--scenario-name", default="Short")
    parser.add_argument("--duration", type=float, default=3.0, help="simulated time [s]")
    parser.add_argument("--every", type=float, default=0.1, help="print period [s]")
    parser.add_argument("--impact", type=float, default=1.0, help="t_impact [s] (force_loop)")
    parser.add_argument("--force", type=float, default=60.0,
                        help="F_filtered [N] (force_loop)")
    parser.add_argument("--speed", type=float, default=1.0,
                        help="speed_scale [-] (trajectory)")
    args = parser.parse_args(argv)
    scenario = LoadScenario(name=args.scenario_name)
    (RunForceLoop if args.block == "force_loop" else RunTrajectory)(scenario, args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
