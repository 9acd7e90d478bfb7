"""KUKA-style external joint torques of the simulated cell."""

from __future__ import annotations

from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import LeafSystem

from grinding.config import Scenario
from grinding.framework.timing import Timed
from grinding.model.arm_model import DeclarePlantContext
from grinding.model.cell_model import MakeArmModel


class ExternalTorqueEstimate(LeafSystem):
    """KUKA-style external joint torques: contact plus the process force.

    tau_ext = tau_contact + J_v(Bq)^T F_process, with Bq the point where the
    process force acts (the contact centroid) on the tool body. One Python
    callback per plant step; the model's context is a cache entry of the
    block's own Context.

    .. pydrake_system::

        name: ExternalTorqueEstimate
        input_ports:
        - state
        - contact_torque
        - process_force_W
        - process_point_W
        output_ports:
        - joint_torque_external
    """

    def __init__(self, scenario: Scenario):
        super().__init__()
        self._model, handles = MakeArmModel(scenario)
        self._context = DeclarePlantContext(self, self._model)
        self._tool_body = handles.tool_body
        self._tool_frame = handles.tool_body.body_frame()
        self._state = self.DeclareVectorInputPort("state", 14)
        self._tau_contact = self.DeclareVectorInputPort("contact_torque", 7)
        self._f = self.DeclareVectorInputPort("process_force_W", 3)
        self._p = self.DeclareVectorInputPort("process_point_W", 3)
        self.DeclareVectorOutputPort("joint_torque_external", 7, Timed(self, self._calc),
                                     prerequisites_of_calc={self.all_input_ports_ticket()})

    def _calc(self, context, output) -> None:
        model, mc = self._model, self._context.Eval(context)
        model.SetPositions(mc, self._state.Eval(context)[:7])
        X_WB = model.EvalBodyPoseInWorld(mc, self._tool_body)
        p_BQ = X_WB.rotation().matrix().T @ (self._p.Eval(context) - X_WB.translation())
        world = model.world_frame()
        J = model.CalcJacobianTranslationalVelocity(
            mc, JacobianWrtVariable.kV, self._tool_frame, p_BQ, world, world)
        output.SetFromVector(self._tau_contact.Eval(context) + J.T @ self._f.Eval(context))
