"""Hybrid control in operational space (Eq. 1-6) and the position loop (Eq. 8).

The operational point is the wrist centre (the joint-6 axis point), placed by
the three positioning joints A1, A2, A3 (our joints 1, 2, 4; E1 is locked and
the spherical wrist, joints 5-7, is under joint impedance, Eq. 14).

Eq. 4 as printed, Gamma = J^-T c J^-1 - Lambda J J^-1, is read as the standard
operational-space Coriolis term (Khatib; Siciliano & Khatib 2016, ch. 7):
Gamma qdot = J^-T c(q, qdot) - Lambda Jdot qdot, where c is the joint-space
Coriolis/centrifugal vector of the positioning joints. mu covers only what
the KUKA controller does not already compensate (``driver.dynamics``,
``driver.compensate_tool_load``: its f_dynamics always holds the arm's
weight, the tool's when its load data is set, and with ``gravity_coriolis``
the Coriolis torques of what its model holds), so nothing is counted twice:
c is the part of the Coriolis torques the KRC leaves
(``ArmModel.coriolis_left``), g Eq. 5's gravity it leaves. When it does not
hold the tool, the tool's gravity torque g acts on every joint: Eq. 5 takes
it on the positioning joints (J^T J^-T g = g), and the combiner adds it on
the others (E1 and the wrist), which the hybrid law does not drive. The
term -Lambda Jdot qdot is the operational space's own and always stays.

The arm's kinematics and dynamics are computed once per tick, from the one
arm model of the controller (:class:`ArmKinematics`), and shared by every
block that needs them.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import MatrixGain, PassThrough

from grinding.config import Scenario
from grinding.control.vec3 import Cross, Inverse3
from grinding.framework.callback_times import Timed
from grinding.framework.selectors import AddConcatenation, AddSelectors
from grinding.model.arm_model import DeclarePlantContext
from grinding.model.cell_model import POSITIONING_JOINTS, WallFacePose

WRIST_JOINTS = (4, 5, 6)


def TaskSpaceInertia(J: np.ndarray, H: np.ndarray, J_inv: np.ndarray | None = None
                     ) -> np.ndarray:
    """Lambda = (J H^-1 J^T)^-1 (Eq. 2).

    For a square J (the positioning joints) this is J^-T H J^-1: one
    closed-form 3x3 inverse, or none when ``J_inv`` (J^-1) is given.
    """
    if J.shape == (3, 3):
        J_inv = Inverse3(J) if J_inv is None else J_inv
        return J_inv.T @ H @ J_inv
    return np.linalg.inv(J @ np.linalg.solve(H, J.T))


def OperationalBias(
    J: np.ndarray, Lambda: np.ndarray, c: np.ndarray, Jdot_qdot: np.ndarray, g: np.ndarray,
    J_inv: np.ndarray | None = None,
) -> np.ndarray:
    """mu = Gamma qdot + eta (Eq. 3-5): J^-T c - Lambda Jdot qdot + J^-T g.

    Args:
        J: 3x3 Jacobian of the operational point w.r.t. the positioning joints.
        Lambda: task-space inertia (Eq. 2).
        c: Coriolis/centrifugal torques of the positioning joints (Drake's
            bias term, on the left-hand side of M vdot + c = tau).
        Jdot_qdot: the operational point's bias acceleration [m/s^2].
        g: gravity torque still to be held by the controller (zero when the
            KUKA controller compensates it all).
        J_inv: J^-1, if already computed (as for TaskSpaceInertia).
    """
    if J_inv is None:
        J_inv = Inverse3(J) if J.shape == (3, 3) else np.linalg.inv(J)
    return J_inv.T @ (c + g) - Lambda @ Jdot_qdot


def HybridForce(
    Lambda: np.ndarray, S_v: np.ndarray, alpha_v: np.ndarray, S_f: np.ndarray,
    F_cmd: np.ndarray, mu: np.ndarray,
) -> np.ndarray:
    """h_c = Lambda S_v alpha_v + S_f F_cmd + mu (Eq. 1)."""
    return Lambda @ (S_v @ alpha_v) + S_f @ F_cmd + mu


def HybridForceOnNormal(Lambda: np.ndarray, alpha_v: np.ndarray, S_f_normal: float,
                        F_cmd: float, n_W: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """h_c of Eq. 1 with only the wall normal force controlled, in closed form.

    With S_f = s n n^T and S_v = I - S_f (:func:`SelectionMatrices`) and the
    force command F_cmd along the pressing direction -n: S_v alpha_v =
    alpha_v - s (n . alpha_v) n and S_f (-F_cmd n) = -s F_cmd n, so h_c =
    Lambda (alpha_v - s (n . alpha_v) n) - s F_cmd n + mu (equal to
    :func:`HybridForce`, tested).
    """
    s = float(S_f_normal)
    return Lambda @ (alpha_v - (s * float(n_W @ alpha_v)) * n_W) - (s * float(F_cmd)) * n_W + mu


def SelectionMatrices(S_f_normal: float, n_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """S_f and S_v (Eq. 9-10) in the world frame, diagonal in the wall frame.

    Only the wall normal is force controlled: S_f = s_f n n^T, S_v = I - S_f.
    """
    S_f = S_f_normal * np.outer(n_W, n_W)
    return S_f, np.eye(3) - S_f


def PositionLoop(
    r_d: np.ndarray, r_d_dot: np.ndarray, r_d_ddot: np.ndarray,
    P_res: np.ndarray, V_res: np.ndarray, K_Pr: float, K_Dr: float,
) -> np.ndarray:
    """alpha_v = r_d_ddot + K_Dr (r_d_dot - V_res) + K_Pr (r_d - P_res) (Eq. 8)."""
    return r_d_ddot + K_Dr * (r_d_dot - V_res) + K_Pr * (r_d - P_res)


def SaturateTorque(tau: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """tau clipped to +-limits, each joint on its own."""
    return np.minimum(np.maximum(tau, -limits), limits)  # np.clip's overhead is larger


# The direct kinematics' outputs, in the order of DirectKinematics's vector; the
# last, "dynamics", is DYNAMICS_LAYOUT (what Eq. 1-6 need of the arm's model).
DYNAMICS_LAYOUT = (("J", 9), ("H", 9), ("c", 3), ("Jdot_v", 3), ("g", 7))
KINEMATICS_LAYOUT = (("p_wrist_W", 3), ("v_wrist_W", 3), ("p_disc_W", 3), ("v_disc_W", 3),
                     ("tool_axis_W", 3), ("R_WS", 9), ("R_WB", 9), ("w_WB_W", 3),
                     ("J_w_wrist", 9),
                     ("dynamics", sum(size for _, size in DYNAMICS_LAYOUT)))
KINEMATICS_SIZE = sum(size for _, size in KINEMATICS_LAYOUT)
_DYNAMICS_START = KINEMATICS_SIZE - KINEMATICS_LAYOUT[-1][1]


class ArmKinematicsCalculator:
    """The arm's kinematics and dynamics at (q, v), for one tick of the controller.

    Everything the blocks need is computed once from the model's plant
    (:class:`grinding.model.arm_model.ArmModel`) and written into one vector
    (KINEMATICS_LAYOUT, world frame): the wrist centre E's position and
    velocity (P_res, V_res of Eq. 8), the disc face centre T's position and
    velocity, the tool axis Tz, the orientations R_WS (F/T sensor) and R_WB
    (the wrist's base frame B, for its inverse kinematics), both row-major,
    w_WB_W (B's angular velocity: the positioning joints' part of the
    flange's angular velocity, joints 1-4 carrying B), J_w_wrist (the
    tool's angular-velocity Jacobian over joints 5-7, row-major), and
    ``dynamics`` (DYNAMICS_LAYOUT): the wrist centre's 3x3 translational
    Jacobian J over the positioning joints, their 3x3 inertia H, the Coriolis
    torques c the KUKA controller leaves to us (``ArmModel.coriolis_left``),
    the bias acceleration Jdot qdot of E, and Eq. 5's g on all 7 joints
    (``ArmModel.UncompensatedGravity``).

    The flange link L7 carries E, the sensor S and the tool T at fixed
    offsets, so one pose (X_WL7), one 6x7 spatial Jacobian (of the point E)
    and one bias acceleration give all of them: J_v(T) = J_v(E) - [p_ET]x J_w.
    """

    def __init__(self, model):
        plant, h = model.plant, model.handles
        self._model, self._plant = model, plant
        self._L7 = model.link7
        self._L7_frame = model.link7.body_frame()
        B = model.wrist_base_frame
        context = plant.CreateDefaultContext()
        X_L7E = plant.CalcRelativeTransform(context, self._L7_frame, h.wrist_frame)
        self._p_L7E = X_L7E.translation().copy()
        X_L7T = plant.CalcRelativeTransform(context, self._L7_frame, h.tool_frame).GetAsMatrix4()
        self._R_L7S = plant.CalcRelativeTransform(
            context, self._L7_frame, h.sensor_frame).rotation().matrix().copy()
        self._X_L4B = B.GetFixedPoseInBodyFrame().GetAsMatrix4()
        self._L4 = B.body()
        self._world = plant.world_frame()
        self._kV = JacobianWrtVariable.kV
        self._idx = list(POSITIONING_JOINTS)
        # [p_L7E (homogeneous), X_L7T]: E and T in L7, as the columns of one 4x5 matrix.
        self._ET_L7 = np.hstack([np.r_[self._p_L7E, 1.0].reshape(4, 1), X_L7T])
        # Flat (row-major) indices: a 4x4's rotation, J_w over joints 5-7 and
        # J_v over the positioning joints of the 6x7 J6, H of the 7x7 M.
        self._R_of_4x4 = np.array([4 * i + j for i in range(3) for j in range(3)])
        self._J_w_wrist = np.array([7 * i + j for i in range(3) for j in WRIST_JOINTS])
        self._J_w_arm = np.array([7 * i + j for i in range(3) for j in range(WRIST_JOINTS[0])])
        self._v_arm = slice(0, WRIST_JOINTS[0])
        self._J_v_positioning = np.array([7 * (3 + i) + j for i in range(3) for j in self._idx])
        self._H_positioning = np.array([7 * i + j for i in self._idx for j in self._idx])
        self._coriolis = model.coriolis_left
        self._gravity = model.gravity_left
        self._no_gravity = np.zeros(7)

    def Calc(self, pc, v: np.ndarray, arm_only=None) -> np.ndarray:
        """The vector (KINEMATICS_LAYOUT) for the state in ``pc``.

        Args:
            pc: The model's plant context, holding q and v.
            v: The same v (joint velocities [rad/s]).
            arm_only: For ``coriolis_left == "tool"``: a context from
                ``ArmModel.CreateArmOnlyContext`` holding the same q and v.
        """
        plant, world, kV = self._plant, self._world, self._kV
        X_WL7 = plant.EvalBodyPoseInWorld(pc, self._L7).GetAsMatrix4()
        # E and T from one product: the columns of X_WL7 [p_L7E, X_L7T].
        ET = X_WL7 @ self._ET_L7
        p_E, X_WT = ET[:3, 0], ET[:, 1:]
        p_T = X_WT[:3, 3]
        R_WB = plant.EvalBodyPoseInWorld(pc, self._L4).GetAsMatrix4() @ self._X_L4B
        J6 = plant.CalcJacobianSpatialVelocity(pc, kV, self._L7_frame, self._p_L7E, world, world)
        V_E = J6 @ v  # [w; v_E]
        v_E = V_E[3:]
        Jdot_v = plant.CalcBiasTranslationalAcceleration(
            pc, kV, self._L7_frame, self._p_L7E, world, world)
        if self._coriolis == "none":
            c = self._no_gravity[:3]
        else:
            c = plant.CalcBiasTerm(pc)
            if arm_only is not None:
                c = c - plant.CalcBiasTerm(arm_only)
            c = c.take(self._idx)
        g = self._model.UncompensatedGravity(pc) if self._gravity else self._no_gravity
        # The matrices' elements as flat, row-major picks (take), one call each.
        return np.concatenate((
            p_E, v_E, p_T, v_E + Cross(V_E[:3], p_T - p_E), X_WT[:3, 2],
            (X_WL7[:3, :3] @ self._R_L7S).ravel(), R_WB.take(self._R_of_4x4),
            J6.take(self._J_w_arm).reshape(3, -1) @ v[self._v_arm], J6.take(self._J_w_wrist),
            J6.take(self._J_v_positioning),
            plant.CalcMassMatrix(pc).take(self._H_positioning), c, Jdot_v.ravel(), g))


class DirectKinematics(LeafSystem):
    """The outputs of :class:`ArmKinematics` as one vector (KINEMATICS_LAYOUT).

    One Python callback per change of q or v (prerequisites: the inputs
    only); the plant context is a cache entry of the block's own Context
    (``DeclarePlantContext``).

    .. pydrake_system::

        name: DirectKinematics
        input_ports:
        - q
        - v
        output_ports:
        - kinematics
    """

    def __init__(self, model):
        super().__init__()
        self._model = model
        self._calculator = ArmKinematicsCalculator(model)
        self._plant_context = DeclarePlantContext(self, model.plant)
        self._arm_only = (DeclarePlantContext(self, model.plant, "arm_only",
                                              model.CreateArmOnlyContext)
                          if model.coriolis_left == "tool" else None)
        self._q = self.DeclareVectorInputPort("q", 7)
        self._v = self.DeclareVectorInputPort("v", 7)
        self.DeclareVectorOutputPort(
            "kinematics", KINEMATICS_SIZE, Timed(self, self._calc),
            prerequisites_of_calc={self.all_input_ports_ticket()})

    def plant_context(self, context):
        """The block's plant context in ``context`` (its workspace)."""
        return self._plant_context.Eval(context)

    def _calc(self, context, output) -> None:
        plant = self._model.plant
        q, v = self._q.Eval(context), self._v.Eval(context)
        pc = self._plant_context.Eval(context)
        plant.SetPositions(pc, q)
        plant.SetVelocities(pc, v)
        arm_only = None
        if self._arm_only is not None:
            arm_only = self._arm_only.Eval(context)
            plant.SetPositions(arm_only, q)
            plant.SetVelocities(arm_only, v)
        output.SetFromVector(self._calculator.Calc(pc, v, arm_only))


class ArmKinematics(Diagram):
    """Direct kinematics and dynamics of the measured arm, for the controller's blocks.

    Outputs (world frame), computed once per tick by :class:`DirectKinematics`
    (one Python callback; :class:`ArmKinematicsCalculator` says what each is)
    and handed out by a Selector (grinding.framework.selectors): p_wrist_W,
    v_wrist_W, p_disc_W, v_disc_W, tool_axis_W, R_WS, R_WB, w_WB_W, J_w_wrist
    and ``dynamics`` (J, H, c, Jdot_v, g: DYNAMICS_LAYOUT, for Eq. 1-6).

    .. pydrake_system::

        name: ArmKinematics
        input_ports:
        - q
        - v
        output_ports:
        - p_wrist_W
        - v_wrist_W
        - p_disc_W
        - v_disc_W
        - tool_axis_W
        - R_WS
        - R_WB
        - w_WB_W
        - J_w_wrist
        - dynamics
    """

    def __init__(self, model):
        super().__init__()
        builder = DiagramBuilder()
        leaf = builder.AddNamedSystem("direct_kinematics", DirectKinematics(model))
        for name in ("q", "v"):
            builder.ExportInput(leaf.GetInputPort(name), name)
        for name, port in AddSelectors(builder, leaf.get_output_port(),
                                       KINEMATICS_LAYOUT).items():
            builder.ExportOutput(port, name)
        builder.BuildInto(self)


class PositionLoopSystem(Diagram):
    """The position loop (Eq. 8) on the wrist centre, as Drake's C++ blocks.

    Eq. 8 is linear in its inputs: alpha_v = [K_Pr I, K_Dr I, I, -K_Pr I,
    -K_Dr I] [r_d; r_d_dot; r_d_ddot; P_res; V_res], one MatrixGain on the
    five inputs joined by a Selector: no Python callback at all.

    .. pydrake_system::

        name: PositionLoopSystem
        input_ports:
        - r_d
        - r_d_dot
        - r_d_ddot
        - P_res
        - V_res
        output_ports:
        - alpha_v
    """

    def __init__(self, K_Pr: float, K_Dr: float):
        super().__init__()
        K_Pr, K_Dr = float(K_Pr), float(K_Dr)
        I3 = np.eye(3)
        builder = DiagramBuilder()
        names = ("r_d", "r_d_dot", "r_d_ddot", "P_res", "V_res")
        entries = [builder.AddNamedSystem(name, PassThrough(3)) for name in names]
        joined = AddConcatenation(builder, [e.get_output_port() for e in entries], "inputs")
        gain = builder.AddNamedSystem("eq8", MatrixGain(
            np.hstack([K_Pr * I3, K_Dr * I3, I3, -K_Pr * I3, -K_Dr * I3])))
        builder.Connect(joined, gain.get_input_port())
        for name, entry in zip(names, entries, strict=True):
            builder.ExportInput(entry.get_input_port(), name)
        builder.ExportOutput(gain.get_output_port(), "alpha_v")
        builder.BuildInto(self)


class OperationalSpaceCombiner(LeafSystem):
    """h_c of Eq. 1 mapped to the positioning joints' torques (Eq. 6).

    S_f acts along the wall normal n (from the scenario's wall pose); F_cmd is
    the force command along the pressing direction -n (positive presses).
    The arm's model enters through ``dynamics`` (ArmKinematics's, computed
    once per tick for every block: J, H, c, Jdot qdot and Eq. 5's g), from
    which Lambda (Eq. 2) and mu (Eq. 3-5) follow. The output is the additive
    torque tau_FRI for all 7 joints (zero on E1 and the wrist, except the
    tool's weight when the KUKA controller lacks its load data), saturated
    at the joint torque limits (the emulated or real KUKA controller
    saturates the total again). One Python callback per tick.

    .. pydrake_system::

        name: OperationalSpaceCombiner
        input_ports:
        - dynamics
        - alpha_v
        - S_f
        - F_cmd
        output_ports:
        - tau
    """

    def __init__(self, scenario: Scenario, model):
        super().__init__()
        self._n_W = WallFacePose(scenario.wall).rotation().matrix()[:, 2].copy()
        self._gravity = model.gravity_left
        self._limits = model.limits["effort"]
        self._idx = list(POSITIONING_JOINTS)
        self._dynamics = self.DeclareVectorInputPort(
            "dynamics", sum(size for _, size in DYNAMICS_LAYOUT))
        self._alpha = self.DeclareVectorInputPort("alpha_v", 3)
        self._S_f = self.DeclareVectorInputPort("S_f", 1)
        self._F = self.DeclareVectorInputPort("F_cmd", 1)
        self.DeclareVectorOutputPort("tau", 7, Timed(self, self._calc),
                                     prerequisites_of_calc={self.all_input_ports_ticket()})

    def _calc(self, context, out) -> None:
        d = self._dynamics.Eval(context)
        J = d[0:9].reshape(3, 3)
        J_inv = Inverse3(J)
        Lambda = TaskSpaceInertia(J, d[9:18].reshape(3, 3), J_inv)
        mu = OperationalBias(J, Lambda, d[18:21], d[21:24], d[24:31][self._idx], J_inv)
        h_c = HybridForceOnNormal(Lambda, self._alpha.Eval(context), self._S_f.Eval(context)[0],
                                  self._F.Eval(context)[0], self._n_W, mu)
        tau = d[24:31].copy() if self._gravity else np.zeros(7)  # the tool's weight, if ours
        tau[self._idx] = J.T @ h_c
        out.SetFromVector(SaturateTorque(tau, self._limits))
