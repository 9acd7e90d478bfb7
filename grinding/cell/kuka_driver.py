"""The emulated KUKA LWR 4+ joint-impedance controller (FRI joint impedance mode).

On the real arm the KUKA controller (KRC) runs, per joint j,

    tau_j = k_j (q_FRI_j - q_j) - D_j qdot_j + tau_FRI_j + f_dyn_j(q, qdot),

with f_dyn its own dynamic model's compensation (the arm's, plus the tool's
if its load data is entered; ``driver.dynamics``: gravity, or gravity and
the Coriolis and centrifugal torques). The KUKA damping is normalised:
D_j = 2 zeta_j sqrt(k_j M_jj(q)), with zeta_j the commanded damping and M_jj
the diagonal of the joint-space inertia. The simulated cell runs this law
itself so that the controller above it sees the same interface in simulation
and on hardware and never compensates anything twice (its mu supplies what
f_dyn leaves, ``grinding.model.arm_model.ArmModel``). The KRC also reports
the external joint torques (:func:`ExternalTorque`), computed here in the
same pass over its model.

Gravity stays in the simulated plant and the driver's f_dyn cancels it: the
driver's model is built from the same model file and numbers as the plant,
so the two agree to rounding (tested). Leaving the arm's weight out of the
plant instead (``MultibodyPlant.set_gravity_enabled``) would save the plant
nothing the driver does not compute anyway: the drives' reported torques
(``joint_torque_measured``) and their saturation include the weight, and
the F/T sensor must feel the tool's.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable, SpatialInertia
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem

from grinding.config import DRIVER_DYNAMICS
from grinding.framework.callback_times import StationBlock, Timed
from grinding.framework.selectors import AddJoin, AddSelectors
from grinding.model.arm_model import DeclarePlantContext


def JointImpedanceTorque(
    q: np.ndarray,
    v: np.ndarray,
    q_cmd: np.ndarray,
    tau_ff: np.ndarray,
    stiffness: np.ndarray,
    damping: np.ndarray,
    M_diag: np.ndarray,
    gravity_comp: np.ndarray,
) -> np.ndarray:
    """KUKA's joint-impedance law (the paper's Eq. 14 plus f_dyn).

    Args:
        q, v: measured joint positions [rad] and velocities [rad/s].
        q_cmd: FRI joint setpoints q_FRI [rad].
        tau_ff: FRI additive torques tau_FRI [N.m].
        stiffness: k_j [N.m/rad], >= 0.
        damping: normalised damping zeta_j [-], >= 0.
        M_diag: diagonal of the joint-space inertia M_jj(q) [kg.m^2].
        gravity_comp: f_dyn, what the KUKA controller's model compensates
            [N.m]: the torque that holds the modelled load against gravity
            (minus Drake's generalized gravity force), plus its Coriolis
            torques with ``driver.dynamics: gravity_coriolis``.

    Returns:
        The joint torques [N.m], before the drives' torque limits.
    """
    D = 2.0 * damping * np.sqrt(np.maximum(stiffness, 0.0) * M_diag)
    return stiffness * (q_cmd - q) - D * v + tau_ff + gravity_comp


def ExternalTorque(tau_contact: np.ndarray, J_To: np.ndarray, tau_process: np.ndarray,
                   F_process: np.ndarray) -> np.ndarray:
    """KUKA-style external joint torques: tau_contact + J_To^T [tau_process; F_process].

    Args:
        tau_contact: The contact's generalized forces on the 7 joints [N.m].
        J_To: 6x7 spatial velocity Jacobian ([w; v]) of the disc face centre
            To, where grinding.cell.process_force applies the process's wrench.
        tau_process: The process's torque on the tool about To, in W [N.m]
            (the drag's moment about To and the spindle's reaction).
        F_process: The process's force on the tool, in W [N].
    """
    return tau_contact + J_To.T @ np.concatenate((tau_process, F_process))


_OUTPUTS = (("actuation", 7), ("joint_torque_external", 7))


# The inputs the law reads at every plant step, joined by a C++ Selector.
_JOINED = (("state", 14), ("position_command", 7), ("torque_command", 7), ("stiffness", 7),
           ("damping", 7))


@StationBlock
class KukaJointImpedance(LeafSystem):
    """EmulatedKukaDriver's work: the joint-impedance law and the external torques.

    One Python callback per change of its inputs (the plant's step, the
    command tick): its output is [actuation (7), joint_torque_external (7)]
    (the external torques NaN while their inputs are not connected). Its
    input ``x_u`` is [state (14), position_command, torque_command,
    stiffness, damping] (``_JOINED``, joined in C++ by the driver). The
    KRC model's context is a cache entry of the block's own Context.

    .. pydrake_system::

        name: KukaJointImpedance
        input_ports:
        - x_u
        - contact_torque
        - process_force_W
        - process_torque_W
        output_ports:
        - y
    """

    def __init__(self, model: MultibodyPlant, effort_limits: np.ndarray, dynamics: str,
                 tool_body, load_data: bool, tool_frame):
        super().__init__()
        self._model = model
        self._coriolis = dynamics == "gravity_coriolis"
        self._tool_frame = tool_frame  # T: its origin To, the disc face centre
        self._world = model.world_frame()
        self._kV = JacobianWrtVariable.kV
        unknown = [] if load_data else list(model.GetBodyIndices(tool_body.model_instance()))

        def Krc():
            # The KRC's model: the arm, and the tool only with its load data (the
            # kinematics, for the external torques' Jacobian, are the same).
            context = model.CreateDefaultContext()
            for index in unknown:
                model.get_body(index).SetSpatialInertiaInBodyFrame(context,
                                                                   SpatialInertia.Zero())
            return context

        self._model_context = DeclarePlantContext(self, model, "krc_model", Krc)
        self._effort = np.asarray(effort_limits, float)
        self._u = self.DeclareVectorInputPort("x_u", sum(n for _, n in _JOINED))
        self._tau_contact = self.DeclareVectorInputPort("contact_torque", 7)
        self._f = self.DeclareVectorInputPort("process_force_W", 3)
        self._tau = self.DeclareVectorInputPort("process_torque_W", 3)
        self._nan7 = np.full(7, np.nan)
        self._origin = np.zeros(3)
        self.DeclareVectorOutputPort("y", 14, Timed(self, self._calc),
                                     prerequisites_of_calc={self.all_input_ports_ticket()})

    def _calc(self, context, output) -> None:
        u = self._u.Eval(context)
        model, mc = self._model, self._model_context.Eval(context)
        model.SetPositionsAndVelocities(mc, u[:14])
        f_dyn = -model.CalcGravityGeneralizedForces(mc)
        if self._coriolis:
            f_dyn += model.CalcBiasTerm(mc)
        tau = JointImpedanceTorque(u[:7], u[7:14], u[14:21], u[21:28], u[28:35], u[35:42],
                                   model.CalcMassMatrix(mc).diagonal(), f_dyn)
        effort = self._effort
        actuation = np.minimum(np.maximum(tau, -effort), effort)
        if not self._tau_contact.HasValue(context):
            output.SetFromVector(np.concatenate((actuation, self._nan7)))
            return
        # The process's wrench acts at the disc face centre To (the tool frame's origin).
        J = model.CalcJacobianSpatialVelocity(
            mc, self._kV, self._tool_frame, self._origin, self._world, self._world)
        output.SetFromVector(np.concatenate((actuation, ExternalTorque(
            self._tau_contact.Eval(context), J, self._tau.Eval(context),
            self._f.Eval(context)))))


class EmulatedKukaDriver(Diagram):
    """The KUKA controller's joint-impedance mode, run on the simulated arm.

    The output ``actuation`` is the law's torque on the arm's 7 joints,
    saturated at the joints' torque limits. (The drives' viscous friction is
    the plant's joint damping, not part of this law.) ``joint_torque_external``
    is what the KRC reports as external torques: the contact's generalized
    forces plus the process wrench's (:func:`ExternalTorque`), from the same
    pass over the model. One Python callback per plant step
    (:class:`KukaJointImpedance`); C++ Selectors join the state and the
    commands it reads and hand out the two ports.

    .. pydrake_system::

        name: EmulatedKukaDriver
        input_ports:
        - state
        - position_command
        - torque_command
        - stiffness
        - damping
        - contact_torque (optional)
        - process_force_W (optional)
        - process_torque_W (optional)
        output_ports:
        - actuation
        - joint_torque_external
    """

    def __init__(self, model: MultibodyPlant, handles, effort_limits: np.ndarray,
                 dynamics: str = "gravity", load_data: bool = True):
        """
        Args:
            model: The arm with its F/T sensor and tool (``MakeArmModel``),
                finalized, 7 dofs: the KRC's dynamic model, its tool massless
                without ``load_data``.
            handles: Its ``CellHandles`` (the tool body and the tool frame T,
                for the external torques).
            effort_limits: Torque limits of the 7 drives [N.m].
            dynamics: What its f_dyn compensates (``driver.dynamics``):
                "gravity" or "gravity_coriolis".
            load_data: Whether the KRC has the tool's load data
                (``driver.compensate_tool_load``).
        """
        super().__init__()
        if model.num_positions() != 7 or model.num_velocities() != 7:
            raise ValueError("EmulatedKukaDriver: the model must have 7 dofs")
        if dynamics not in DRIVER_DYNAMICS:
            raise ValueError(f"dynamics must be one of {DRIVER_DYNAMICS}, got '{dynamics}'")
        builder = DiagramBuilder()
        law = builder.AddNamedSystem("law", KukaJointImpedance(
            model, effort_limits, dynamics, handles.tool_body, load_data, handles.tool_frame))
        join, joined = AddJoin(builder, _JOINED, "state_and_commands")
        builder.Connect(joined, law.GetInputPort("x_u"))
        for name, _ in _JOINED:
            builder.ExportInput(join.GetInputPort(name), name)
        for name in ("contact_torque", "process_force_W", "process_torque_W"):
            builder.ExportInput(law.GetInputPort(name), name)
        for name, port in AddSelectors(builder, law.GetOutputPort("y"), _OUTPUTS).items():
            builder.ExportOutput(port, name)
        builder.BuildInto(self)
