"""A force law of your own in place of the paper's ForceLoop, with the same ports.

What it shows: ``BuildClosedLoop(scenario, force_law=factory)`` (also
``MakeController``/``MakeSmoothController``) puts the system that
``factory(scenario)`` returns where the paper's ``ForceLoop`` sits in the
controller (subsystem "force_loop"). It must have ForceLoop's ports, sizes 1
(``grinding.diagrams.smooth_controller.FORCE_LAW_INPUTS`` and
``FORCE_LAW_OUTPUTS``):

- inputs ``t_impact`` (the transition's latched impact time, +inf before),
  ``t_contact`` (the first felt contact, +inf before), ``F_filtered`` (the
  filtered normal force [N], positive pressing), ``v_normal`` (the tool's
  speed toward the wall [m/s]);
- outputs ``F_d`` (the reference [N], logged and checked by the safety
  supervisor) and ``F_cmd`` (the force the operational-space combiner
  applies through S_f, Eq. 1-6 [N]).

The law here, ``SoftStartForceLaw``, is a user's: an exponential soft start
F_d = F_final (1 - exp(-(t - t_impact) / tau)) instead of Eq. 13's ramp,
and F_cmd = F_d + K_P (F_d - F_filtered) - D v_normal, the feedback only
from the first felt contact on (before it the filtered force is sensor
noise). A stateless LeafSystem: both outputs are computed from the inputs
at the last control tick's time, as ForceLoop answers its tick's inputs.
The default (no ``force_law``) is the paper's ForceLoop, unchanged.

It prints the run's force every ``--every`` seconds: the station's true
contact force (along the wall normal), F_filtered, and the law's F_d and
F_cmd. On ``Short`` the disc touches at about 6.4 s.

Run::

    .venv/bin/python examples/custom_force_law.py [--duration 9] [--tau 0.3]
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import LeafSystem

from grinding import BuildClosedLoop, LoadScenario
from grinding.diagrams.station import InitializeContext
from grinding.model.cell_model import RealWallPose


class SoftStartForceLaw(LeafSystem):
    """F_d = F_final (1 - exp(-(t - t_impact) / tau)); F_cmd = F_d + K_P (F_d - F) - D v_n.

    Args:
        F_final: The target force [N].
        tau_s: The soft start's time constant [s], > 0.
        K_P: The proportional force gain [-], >= 0.
        D_Ns_per_m: The damping along the wall normal [N.s/m], >= 0.
        rate_hz: The control rate [Hz]: the law uses the last tick's time.
    """

    def __init__(self, F_final: float, tau_s: float, K_P: float, D_Ns_per_m: float,
                 rate_hz: float):
        super().__init__()
        if not tau_s > 0.0:
            raise ValueError(f"tau_s must be > 0, got {tau_s}")
        self._F_final, self._tau, self._K_P, self._D = F_final, tau_s, K_P, D_Ns_per_m
        self._rate = rate_hz
        for name in ("t_impact", "t_contact", "F_filtered", "v_normal"):
            self.DeclareVectorInputPort(name, 1)
        depends = {self.all_input_ports_ticket(), self.time_ticket()}
        self.DeclareVectorOutputPort("F_d", 1, lambda context, out: out.SetAtIndex(
            0, self._Law(context)[0]), prerequisites_of_calc=depends)
        self.DeclareVectorOutputPort("F_cmd", 1, lambda context, out: out.SetAtIndex(
            0, self._Law(context)[1]), prerequisites_of_calc=depends)

    def _Law(self, context) -> tuple[float, float]:
        t = math.floor(context.get_time() * self._rate + 1e-6) / self._rate  # the tick
        t_impact, t_contact, F, v_n = (float(self.GetInputPort(name).Eval(context)[0]) for name
                                       in ("t_impact", "t_contact", "F_filtered", "v_normal"))
        F_d = (self._F_final * (1.0 - math.exp(-(t - t_impact) / self._tau))
               if t > t_impact else 0.0)  # t_impact is +inf before the impact
        feedback = self._K_P * (F_d - F) if t > t_contact and math.isfinite(F) else 0.0
        damping = self._D * v_n if math.isfinite(v_n) else 0.0
        return F_d, F_d + feedback - damping


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario-name", default="Short")
    parser.add_argument("--duration", type=float, default=9.0, help="simulated time [s]")
    parser.add_argument("--every", type=float, default=0.5, help="print period [s]")
    parser.add_argument("--tau", type=float, default=0.3, help="soft start's tau [s]")
    args = parser.parse_args(argv)

    scenario = LoadScenario(name=args.scenario_name)

    def factory(s):
        return SoftStartForceLaw(s.task.force_N, args.tau, s.gains.K_PF,
                                 s.gains.force_damping_Ns_per_m, s.control.rate_hz)

    loop = BuildClosedLoop(scenario, force_law=factory)
    law = loop.controller.GetSubsystemByName("force_loop")
    print(f"force_loop: {type(law).__name__} (tau {args.tau:g} s, "
          f"F_final {scenario.task.force_N:g} N)")
    simulator = Simulator(loop.diagram)
    root = simulator.get_mutable_context()
    InitializeContext(loop.diagram, root, scenario)
    simulator.Initialize()
    station = loop.station.GetMyContextFromRoot(root)
    controller = loop.controller.GetMyContextFromRoot(root)
    n_W = RealWallPose(scenario).rotation().matrix()[:, 2]
    print(f"{'t_s':>6} {'contact_N':>10} {'F_filtered_N':>13} {'F_d_N':>7} {'F_cmd_N':>8}")
    for t in np.arange(args.every, args.duration + 1e-9, args.every):
        simulator.AdvanceTo(float(t))
        contact = 0.0 + loop.station.GetOutputPort("true_contact_force_W").Eval(station) @ n_W
        filtered, F_d, F_cmd = (loop.controller.GetOutputPort(name).Eval(controller)[0]
                                for name in ("F_filtered", "F_d", "F_cmd"))
        print(f"{t:6.2f} {contact:10.2f} {filtered:13.2f} {F_d:7.2f} {F_cmd:8.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
