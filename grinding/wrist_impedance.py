"""The wrist's joint impedance (Eq. 14) and the joint-impedance commands.

The KUKA controller realises tau_j = k_j (q_FRI_j - q_j) + D(d_j) + tau_FRI_j
(Eq. 14, plus its own dynamics); this block chooses what it is sent:

- positioning joints 1, 2, 4: stiffness 0 and damping 0 (they are torque
  controlled through tau_FRI by the operational-space combiner); their
  setpoint follows the measured position;
- the locked redundant joint E1 (joint 3): a high stiffness holding its
  initial angle (``robot.locked_joint_stiffness_Nm_per_rad``);
- the spherical wrist, joints 5-7: the paper's k_i and d_i (Table 1), with
  setpoints at the wrist angles of the initial pose, where the disc faces the
  wall: the wrist complies so the disc lies flat on the wall.

Damping is KUKA's normalised damping (see ``grinding.kuka_driver``).
"""

import numpy as np
from pydrake.systems.framework import LeafSystem

from grinding.opspace import WRIST_JOINTS
from grinding.scenario import Scenario


def JointImpedanceCommands(scenario: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The constant parts: (wrist and E1 setpoints, stiffness, damping), 7 each.

    The setpoint vector holds NaN on the torque-controlled joints, whose
    setpoint follows the measured position.
    """
    q0 = np.radians(scenario.robot.initial_q_deg)
    setpoint = np.full(7, np.nan)
    k = np.zeros(7)
    d = np.zeros(7)
    lock = scenario.robot.locked_joint - 1
    setpoint[lock] = q0[lock]
    k[lock] = scenario.robot.locked_joint_stiffness_Nm_per_rad
    d[lock] = scenario.robot.locked_joint_damping
    for j in WRIST_JOINTS:
        setpoint[j] = q0[j]
        k[j] = scenario.gains.k_i_Nm_per_rad
        d[j] = scenario.gains.d_i
    return setpoint, k, d


class WristImpedance(LeafSystem):
    """Joint-impedance setpoints, stiffness and damping for the KUKA interface.

    .. pydrake_system::

        name: WristImpedance
        input_ports:
        - q
        output_ports:
        - position_command
        - stiffness
        - damping
    """

    def __init__(self, scenario: Scenario):
        super().__init__()
        self._setpoint, k, d = JointImpedanceCommands(scenario)
        self._follow = np.isnan(self._setpoint)
        self._q = self.DeclareVectorInputPort("q", 7)
        self.DeclareVectorOutputPort("position_command", 7, self._calc_setpoint)
        self.DeclareVectorOutputPort(
            "stiffness", 7, lambda context, out: out.SetFromVector(k),
            prerequisites_of_calc={self.nothing_ticket()})
        self.DeclareVectorOutputPort(
            "damping", 7, lambda context, out: out.SetFromVector(d),
            prerequisites_of_calc={self.nothing_ticket()})

    def _calc_setpoint(self, context, out) -> None:
        q = self._q.Eval(context)
        out.SetFromVector(np.where(self._follow, q, self._setpoint))
