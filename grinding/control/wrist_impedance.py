"""The wrist's joint impedance (Eq. 14) and the joint-impedance commands.

The KUKA controller realises tau_j = k_j (q_FRI_j - q_j) + D(d_j) + tau_FRI_j
(Eq. 14, plus its own dynamics); this block chooses what it is sent:

- positioning joints 1, 2, 4: stiffness 0 and damping 0 (they are torque
  controlled through tau_FRI by the operational-space combiner); their
  setpoint follows the measured position;
- the locked redundant joint E1 (joint 3): a high stiffness holding its
  initial angle (``robot.locked_joint_stiffness_Nm_per_rad``);
- the spherical wrist, joints 5-7: the paper's k_i and d_i (Table 1), with
  the setpoints ``gains.wrist_setpoint`` names. Eq. 14 sends a desired joint
  value q_j^FRI and says no more of it; our reading of the paper as printed
  ("initial") is a fixed q_FRI, the wrist angles of the start pose, where the
  disc faces the wall. Ours ("flat_on_wall", the default) puts the disc's
  axis along the wall's normal (Tz = -Pz) at the measured positioning
  joints: joints 5 and 6 from a closed-form inverse kinematics of the
  spherical wrist (``WristAxisAngles``), recomputed every tick since they
  depend on where the positioning joints have carried the wrist, and joint 7
  (the roll about the disc's own axis, of which the disc is symmetric) held
  at the start pose's angle, so it never winds toward its limit along the
  path. The fixed setpoints tilt the disc by several degrees along the path.

Damping is KUKA's normalised damping (see ``grinding.cell.kuka_driver``).

``WristMomentCompensation`` adds what the paper names as its next step
("active orientation control to better overcome the lateral forces and keep
the normal force centered on the tool"): the wrist motors cancel the moment
of the measured lateral force about the wrist centre (F L for a lever L from
the wrist to the face), so the normal force need not, through an offset of
its centre of pressure. It is selectable (``gains.wrist_moment_compensation``;
off, the default, is the paper's law); benchmarks/ablation.md says what it
buys, benchmarks/robustness_compensation.md what it costs: acting on the
moving average's lateral force 0.1 s late it rings at 3.5-4 Hz on a tilted
wall, and on a faster estimate (``gains.wrist_moment_filter_samples``) it
feeds on the tool's own inertia, which the F/T sensor feels with the
contact's force.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from grinding.config import Scenario
from grinding.control.opspace import WRIST_JOINTS
from grinding.control.vec3 import Cross
from grinding.framework.callback_times import Timed
from grinding.model.arm_model import ArmModel
from grinding.model.cell_model import DesiredToolOrientation
from grinding.model.kinematics import StartPose


def _Wrap(angle: float, near: float) -> float:
    """angle + 2 pi k, the nearest to ``near``."""
    return near + math.remainder(angle - near, 2.0 * math.pi)


def SphericalWristAngles(R_BL7: np.ndarray, q_near: np.ndarray) -> np.ndarray:
    """Joints 5-7 of the LWR 4+ that give the flange link the orientation R_BL7.

    The LWR's wrist axes are +z, -y, +z (joints 5, 6, 7), intersecting, with
    all three joint frames aligned at zero, so R_BL7 = Rz(q5) Ry(-q6) Rz(q7):
    a z-y-z Euler decomposition with the middle angle negated. Of its two
    branches (q5, q6, q7) and (q5 + pi, -q6, q7 + pi) the one nearest to
    ``q_near`` is returned, each angle wrapped to the nearest of its 2 pi
    copies. At the singularity q6 = 0 only q5 + q7 is defined: q5 stays at
    ``q_near[0]``.

    Args:
        R_BL7: 3x3 rotation of link 7 in the wrist's base frame B (joint 5's
            parent frame, on link 4).
        q_near: current joints 5-7 [rad], to choose the branch.

    Returns:
        (q5, q6, q7) [rad]; NaN if R_BL7 or q_near is not finite.
    """
    # On Python floats: numpy's per-element overhead dominates at this size.
    (r00, _, r02), (r10, _, r12), (r20, r21, r22) = np.asarray(R_BL7, float).tolist()
    n5, n6, n7 = np.asarray(q_near, float).tolist()
    sin_b = math.hypot(r02, r12)
    if sin_b < 1e-9:  # q6 = 0 (or pi): only the sum (or difference) is known.
        beta = 0.0 if r22 > 0 else math.pi
        total = math.atan2(r10, r00) if r22 > 0 else math.atan2(-r10, -r00)
        q7 = (total - n5) if r22 > 0 else (n5 - total)
        return np.array([n5, _Wrap(-beta, n6), _Wrap(q7, n7)])
    best, best_cost = None, math.inf
    for s in (1.0, -1.0):
        q = (_Wrap(math.atan2(s * r12, s * r02), n5),
             _Wrap(-math.atan2(s * sin_b, r22), n6),
             _Wrap(math.atan2(s * r21, -s * r20), n7))
        cost = (q[0] - n5) ** 2 + (q[1] - n6) ** 2 + (q[2] - n7) ** 2
        if cost < best_cost:
            best, best_cost = q, cost
    return np.full(3, math.nan) if best is None else np.array(best)  # None: R_BL7 had a NaN


def WristAxisAngles(a_B: np.ndarray, q_near: np.ndarray) -> np.ndarray:
    """Joints 5 and 6 of the LWR 4+ that point link 7's z axis along ``a_B``.

    With R_BL7 = Rz(q5) Ry(-q6) Rz(q7) (``SphericalWristAngles``), link 7's z
    in the wrist's base frame B is (-sin q6 cos q5, -sin q6 sin q5, cos q6),
    whatever q7 (the roll about that axis). Of its two branches the one
    nearest ``q_near`` (q5, q6) is returned, each angle wrapped to the nearest
    of its 2 pi copies; along the axis of joint 5 (q6 = 0) q5 stays at
    ``q_near[0]``.

    Args:
        a_B: the wanted direction of link 7's z (the disc's axis) in B.
        q_near: current joints 5, 6 [rad], to choose the branch.

    Returns:
        (q5, q6) [rad]; NaN if an input is not finite.
    """
    ax, ay, az = np.asarray(a_B, float).tolist()
    n5, n6 = np.asarray(q_near, float).tolist()[:2]
    norm = math.sqrt(ax * ax + ay * ay + az * az)
    if not (math.isfinite(norm) and norm > 0.0 and math.isfinite(n5) and math.isfinite(n6)):
        return np.full(2, math.nan)
    ax, ay, az = ax / norm, ay / norm, az / norm
    sin_b = math.hypot(ax, ay)
    if sin_b < 1e-9:
        return np.array([n5, _Wrap(0.0 if az > 0 else math.pi, n6)])
    best, best_cost = None, math.inf
    for s in (1.0, -1.0):
        q = (_Wrap(math.atan2(-s * ay, -s * ax), n5), _Wrap(math.atan2(s * sin_b, az), n6))
        cost = (q[0] - n5) ** 2 + (q[1] - n6) ** 2
        if cost < best_cost:
            best, best_cost = q, cost
    return np.array(best)


def LeadTimes(stiffness: np.ndarray, damping: np.ndarray, M_diag: np.ndarray) -> np.ndarray:
    """How long a joint held by the KUKA impedance lags a moving setpoint [s]: D_j / k_j.

    The KRC's law k (q_FRI - q) - D q' (Eq. 14, D = 2 zeta sqrt(k M_jj),
    grinding.cell.kuka_driver) follows a setpoint moving at a steady speed
    w with the error D w / k: it lags it by T = D / k = 2 zeta sqrt(M_jj / k).
    Sending the setpoint T ahead, q_FRI + T q_FRI', cancels that lag:
    k (q_FRI + T q_FRI' - q) - D q' = k (q_FRI - q) - D (q' - q_FRI'), the
    damper acting on the error's speed. 0 where the stiffness is 0.

    Args:
        stiffness, damping: k_j [N.m/rad] and KUKA's normalised zeta_j [-].
        M_diag: the joint-space inertia's diagonal M_jj [kg.m^2].
    """
    k = np.asarray(stiffness, float)
    out = np.zeros_like(k)
    held = k > 0.0
    out[held] = 2.0 * np.asarray(damping, float)[held] * np.sqrt(
        np.asarray(M_diag, float)[held] / k[held])
    return out


# The step over which the wrist's setpoint speed is taken [s] (the setpoint at
# B's orientation that far ahead, at its angular velocity): short against the
# lag it cancels, long against rounding.
_LEAD_STEP_S = 1e-3


def JointImpedanceCommands(scenario: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The constant parts: (E1's setpoint, stiffness, damping), 7 each.

    The setpoint vector holds NaN on the joints whose setpoint is computed
    each tick (the torque-controlled joints follow the measured position;
    joints 5 and 6 from ``WristAxisAngles``).
    """
    q0 = StartPose(scenario)
    setpoint = np.full(7, np.nan)
    k = np.zeros(7)
    d = np.zeros(7)
    lock = scenario.robot.locked_joint - 1
    setpoint[lock] = q0[lock]
    k[lock] = scenario.robot.locked_joint_stiffness_Nm_per_rad
    d[lock] = scenario.robot.locked_joint_damping
    for j in WRIST_JOINTS:
        k[j] = scenario.gains.k_i_Nm_per_rad
        d[j] = scenario.gains.d_i
    return setpoint, k, d


class WristImpedance(LeafSystem):
    """Joint-impedance setpoints, stiffness and damping for the KUKA interface.

    Input ``R_WB`` is the orientation of the wrist's base frame B (joint 5's
    parent frame on link 4) from the measured positions (row-major, 9), as
    ``ArmKinematics`` outputs it; ``w_WB_W`` (declared with
    ``gains.wrist_setpoint_lead`` and "flat_on_wall") B's angular velocity:
    the flat-on-wall setpoints of joints 5 and 6 are then sent
    :func:`LeadTimes` ahead (q_set + T q_set', q_set' from the setpoint at
    B's orientation _LEAD_STEP_S ahead), so the wrist does not trail them.
    The lead times come from the arm model's inertia at the start pose (the
    wrist's M_jj changes little along a path; tested). Unconnected, no lead.

    .. pydrake_system::

        name: WristImpedance
        input_ports:
        - q
        - R_WB
        - w_WB_W (optional)
        output_ports:
        - position_command
        - stiffness
        - damping
    """

    def __init__(self, scenario: Scenario, model: ArmModel | None = None):
        """
        Args:
            scenario: The gains (k_i, d_i, ``gains.wrist_setpoint``), the
                locked joint, the start pose and the wall.
            model: The controller's arm model (default: one built here).
        """
        super().__init__()
        self._setpoint, k, d = JointImpedanceCommands(scenario)
        self._follow = np.isnan(self._setpoint)
        self._follow[list(WRIST_JOINTS)] = False
        self._wrist = np.array(WRIST_JOINTS)
        self._track = scenario.gains.wrist_setpoint == "flat_on_wall"
        # Eq. 14 as printed: q_FRI fixed at the start pose's wrist; flat_on_wall
        # holds joint 7 (the roll about the disc's axis) there too.
        model = ArmModel(scenario) if model is None else model
        self._setpoint[self._wrist] = model.q0[self._wrist]
        # The disc's axis, the wall's inward normal, along link 7's z: the tool
        # is welded along the flange's axis (checked).
        plant = model.plant
        R_L7T = plant.CalcRelativeTransform(
            plant.CreateDefaultContext(), model.link7.body_frame(),
            model.handles.tool_frame).rotation().matrix()
        if not np.allclose(R_L7T[:, 2], [0.0, 0.0, 1.0], atol=1e-9):
            raise ValueError("WristImpedance: the tool's axis must be link 7's z axis")
        self._axis_W = DesiredToolOrientation(scenario)[:, 2].copy()
        self._q = self.DeclareVectorInputPort("q", 7)
        self._R_WB = self.DeclareVectorInputPort("R_WB", 9)
        self._w_WB = None
        if self._track and scenario.gains.wrist_setpoint_lead:
            context = plant.CreateDefaultContext()
            plant.SetPositions(context, model.q0)
            lead = LeadTimes(k, d, np.diag(plant.CalcMassMatrix(context)))
            self._lead = lead[self._wrist[:2]] / _LEAD_STEP_S
            self._w_WB = self.DeclareVectorInputPort("w_WB_W", 3)
        self.DeclareVectorOutputPort("position_command", 7, Timed(self, self._CalcSetpoint),
                                     prerequisites_of_calc={self.all_input_ports_ticket()})
        # Constant: computed once per Context (no prerequisite), never again.
        self.DeclareVectorOutputPort(
            "stiffness", 7, Timed(self, lambda context, out: out.SetFromVector(k)),
            prerequisites_of_calc={self.nothing_ticket()})
        self.DeclareVectorOutputPort(
            "damping", 7, Timed(self, lambda context, out: out.SetFromVector(d)),
            prerequisites_of_calc={self.nothing_ticket()})

    def _CalcSetpoint(self, context, out) -> None:
        q = self._q.Eval(context)
        setpoint = np.where(self._follow, q, self._setpoint)
        if self._track:
            R_WB = self._R_WB.Eval(context).reshape(3, 3)
            q_56 = q[self._wrist[:2]]
            now = WristAxisAngles(R_WB.T @ self._axis_W, q_56)
            if self._w_WB is not None and self._w_WB.HasValue(context):
                # The setpoint at B's orientation a short step ahead: a_B moves as
                # R_WB^T (a - h w x a).
                w = self._w_WB.Eval(context)
                ahead = WristAxisAngles(
                    R_WB.T @ (self._axis_W - _LEAD_STEP_S * Cross(w, self._axis_W)), now)
                now = now + self._lead * (ahead - now)
            setpoint[self._wrist[:2]] = now
        out.SetFromVector(setpoint)


def WristMomentTorques(
    F_lateral_W: np.ndarray, p_wrist_W: np.ndarray, p_disc_W: np.ndarray,
    J_w_wrist: np.ndarray,
) -> np.ndarray:
    """Wrist torques that cancel the lateral force's moment about the wrist centre.

    The lateral force F acts at the disc face's centre p_disc; its moment
    about the wrist centre E is (p_disc - p_E) x F, and the wrist joints
    (whose axes meet at E, so forces at E load none of them) apply the
    opposite moment: tau = J_w^T (-(p_disc - p_E) x F), with J_w the tool's
    angular-velocity Jacobian for joints 5-7.

    Returns:
        tau for joints 5-7 [N.m].
    """
    M = -Cross(np.asarray(p_disc_W) - np.asarray(p_wrist_W), F_lateral_W)
    return np.asarray(J_w_wrist).reshape(3, 3).T @ M


class WristMomentCompensation(LeafSystem):
    """Additive wrist torques cancelling the moment of the lateral force (7 joints).

    Inputs: the filtered lateral force F_lateral_W, the wrist centre p_wrist_W,
    the disc face centre p_disc_W and J_w_wrist (row-major 3x3), all from the
    measured state. Output ``tau``: zero except on joints 5-7, ``fraction``
    (``gains.wrist_moment_compensation_fraction``) of the cancelling torques.

    .. pydrake_system::

        name: WristMomentCompensation
        input_ports:
        - F_lateral_W
        - p_wrist_W
        - p_disc_W
        - J_w_wrist
        output_ports:
        - tau
    """

    def __init__(self, fraction: float = 1.0):
        super().__init__()
        self._fraction = float(fraction)
        self._ports = [self.DeclareVectorInputPort(name, size) for name, size in (
            ("F_lateral_W", 3), ("p_wrist_W", 3), ("p_disc_W", 3), ("J_w_wrist", 9))]
        self._wrist = list(WRIST_JOINTS)
        self.DeclareVectorOutputPort("tau", 7, Timed(self, self._calc),
                                     prerequisites_of_calc={self.all_input_ports_ticket()})

    def _calc(self, context, out) -> None:
        tau = out.get_mutable_value()
        tau[:] = 0.0
        tau[self._wrist] = self._fraction * WristMomentTorques(
            *(p.Eval(context) for p in self._ports))
