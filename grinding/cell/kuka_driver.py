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
f_dyn leaves, ``grinding.model.arm_model.ArmModel``).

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
from pydrake.systems.framework import BasicVector, LeafSystem

from grinding.config import DRIVER_DYNAMICS
from grinding.framework.timing import Timed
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


class EmulatedKukaDriver(LeafSystem):
    """The KUKA controller's joint-impedance mode, run on the simulated arm.

    The output is the actuation of the arm's 7 joints, saturated at the
    joints' torque limits. (The drives' viscous friction is the plant's joint
    damping, not part of this law.) One Python callback per change of its
    inputs (the plant's step, the command tick); the model's context is a
    cache entry of the block's own Context.

    .. pydrake_system::

        name: EmulatedKukaDriver
        input_ports:
        - state
        - position_command
        - torque_command
        - stiffness
        - damping
        output_ports:
        - actuation
    """

    def __init__(
        self,
        model: MultibodyPlant,
        effort_limits: np.ndarray,
        dynamics: str = "gravity",
    ):
        """
        Args:
            model: The KUKA controller's dynamic model (arm, plus tool load if
                it has its load data), finalized, 7 dofs.
            effort_limits: Torque limits of the 7 drives [N.m].
            dynamics: What its f_dyn compensates (``driver.dynamics``):
                "gravity" or "gravity_coriolis".
        """
        super().__init__()
        if model.num_positions() != 7 or model.num_velocities() != 7:
            raise ValueError("EmulatedKukaDriver: the model must have 7 dofs")
        if dynamics not in DRIVER_DYNAMICS:
            raise ValueError(f"dynamics must be one of {DRIVER_DYNAMICS}, got '{dynamics}'")
        self._model = model
        self._coriolis = dynamics == "gravity_coriolis"
        self._model_context = DeclarePlantContext(self, model)
        self._effort = np.asarray(effort_limits, float)
        self._state = self.DeclareVectorInputPort("state", 14)
        self._q_cmd = self.DeclareVectorInputPort("position_command", 7)
        self._tau_ff = self.DeclareVectorInputPort("torque_command", 7)
        self._k = self.DeclareVectorInputPort("stiffness", 7)
        self._zeta = self.DeclareVectorInputPort("damping", 7)
        self.DeclareVectorOutputPort("actuation", 7, Timed(self, self._calc_actuation),
                                     prerequisites_of_calc={self.all_input_ports_ticket()})

    def _calc_actuation(self, context, output: BasicVector) -> None:
        x = self._state.Eval(context)
        model, mc = self._model, self._model_context.Eval(context)
        model.SetPositionsAndVelocities(mc, x)
        f_dyn = -model.CalcGravityGeneralizedForces(mc)
        if self._coriolis:
            f_dyn += model.CalcBiasTerm(mc)
        tau = JointImpedanceTorque(
            x[:7], x[7:], self._q_cmd.Eval(context), self._tau_ff.Eval(context),
            self._k.Eval(context), self._zeta.Eval(context),
            model.CalcMassMatrix(mc).diagonal(), f_dyn)
        effort = self._effort
        output.SetFromVector(np.minimum(np.maximum(tau, -effort), effort))
