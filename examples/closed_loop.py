"""The closed loop by hand: the station and the controller connected port by port.

What it shows: the two halves of the loop built by ``grinding.MakeStation``
(the simulated cell) and ``grinding.MakeController`` (the paper's Figure 2),
added to one ``DiagramBuilder`` and connected on their named ports: the
controller's four KUKA joint-impedance commands into the station, the
station's three measurements into the controller. That is what
``grinding.BuildClosedLoop`` does (plus a logger and the fault layers); here
it is written out. Then, in the order the docstrings require: a
``Simulator``, ``InitializeContext`` once on its root context (the one seed
of every noise source, the locked joint), ``Initialize``, ``AdvanceTo``.

It prints, every ``--every`` seconds, the contact force three ways:

- ``contact_N``: the station's ``true_contact_force_W`` (the wall's force on
  the disc from the contact solver, simulation truth, never seen by the
  controller) along the wall's normal, positive pressing;
- ``F_normal_N``: the controller's ``F_normal``, the F/T sensor's normal
  force (raw, what the paper calls F_res before the filter);
- ``F_filtered_N``: the controller's ``F_filtered``, its moving average
  (Eq. 7's filter, the force loop's feedback);

and ``F_d_N``, the force reference (Eq. 13). On ``Short`` the disc touches
the wall at about 6.4 s; the default 8 s shows the touch-down and the force
ramp to 80 N.

Run::

    .venv/bin/python examples/closed_loop.py [--duration 8] [--scenario-name Short]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from grinding import LoadScenario, MakeController, MakeStation
from grinding.diagrams.station import InitializeContext
from grinding.model.cell_model import RealWallPose


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario-name", default="Short")
    parser.add_argument("--duration", type=float, default=8.0, help="simulated time [s]")
    parser.add_argument("--every", type=float, default=0.5, help="print period [s]")
    args = parser.parse_args(argv)

    scenario = LoadScenario(name=args.scenario_name)
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeStation(scenario))
    controller = builder.AddNamedSystem("controller", MakeController(scenario))
    # The commands: the controller's outputs into the station's inputs.
    builder.Connect(controller.GetOutputPort("joint_position_command"),
                    station.GetInputPort("joint_position_command"))
    builder.Connect(controller.GetOutputPort("joint_torque_command"),
                    station.GetInputPort("joint_torque_command"))
    builder.Connect(controller.GetOutputPort("joint_stiffness"),
                    station.GetInputPort("joint_stiffness"))
    builder.Connect(controller.GetOutputPort("joint_damping"),
                    station.GetInputPort("joint_damping"))
    # The measurements: the station's outputs into the controller's inputs.
    builder.Connect(station.GetOutputPort("joint_position_measured"),
                    controller.GetInputPort("joint_position_measured"))
    builder.Connect(station.GetOutputPort("joint_velocity_estimated"),
                    controller.GetInputPort("joint_velocity_estimated"))
    builder.Connect(station.GetOutputPort("ft_wrench_S"),
                    controller.GetInputPort("ft_wrench_S"))
    diagram = builder.Build()

    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    InitializeContext(diagram, root, scenario)  # once, before Initialize
    simulator.Initialize()

    station_context = station.GetMyContextFromRoot(root)
    controller_context = controller.GetMyContextFromRoot(root)
    n_W = RealWallPose(scenario).rotation().matrix()[:, 2]  # the wall's normal (out of it)
    print(f"{'t_s':>6} {'contact_N':>10} {'F_normal_N':>11} {'F_filtered_N':>13} {'F_d_N':>7}")
    for t in np.arange(args.every, args.duration + 1e-9, args.every):
        simulator.AdvanceTo(float(t))
        contact = 0.0 + station.GetOutputPort("true_contact_force_W").Eval(station_context) @ n_W
        raw, filtered, F_d = (controller.GetOutputPort(name).Eval(controller_context)[0]
                              for name in ("F_normal", "F_filtered", "F_d"))
        print(f"{t:6.2f} {contact:10.2f} {raw:11.2f} {filtered:13.2f} {F_d:7.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
