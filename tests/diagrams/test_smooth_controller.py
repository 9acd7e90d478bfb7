"""grinding.diagrams.smooth_controller: the paper's controller as one diagram.

A user's force law sits in the force loop's place (the default is the paper's ForceLoop,
unchanged); a law without ForceLoop's ports is refused by name.
"""

import numpy as np
import pytest
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from conftest import quiet_scenario
from grinding.control.force_loop import ForceLoop
from grinding.diagrams.smooth_controller import (
    FORCE_LAW_INPUTS,
    MakeForceLoop,
    MakeSmoothController,
)
from grinding.model.kinematics import StartPose


class ConstantLaw(LeafSystem):
    """A force law with ForceLoop's ports: F_d = 11 N, F_cmd = 42 N, whatever comes in."""

    def __init__(self):
        super().__init__()
        for name in FORCE_LAW_INPUTS:
            self.DeclareVectorInputPort(name, 1)
        self.DeclareVectorOutputPort("F_d", 1, lambda c, out: out.SetAtIndex(0, 11.0))
        self.DeclareVectorOutputPort("F_cmd", 1, self._Cmd)

    def _Cmd(self, context, out: BasicVector) -> None:
        for name in FORCE_LAW_INPUTS:  # every input is wired (Eval raises otherwise)
            self.GetInputPort(name).Eval(context)
        out.SetAtIndex(0, 42.0)


def _EvalController(controller, q):
    context = controller.CreateDefaultContext()
    controller.GetInputPort("joint_position_measured").FixValue(context, q)
    controller.GetInputPort("joint_velocity_estimated").FixValue(context, np.zeros(7))
    controller.GetInputPort("ft_wrench_S").FixValue(context, np.zeros(6))
    return context


def _Wiring(diagram):
    """The diagram's connections by system and port names, and its exported port names."""
    connections = sorted(
        (dst.get_name(), dst.get_input_port(i).get_name(), src.get_name(),
         src.get_output_port(j).get_name())
        for (dst, i), (src, j) in diagram.connection_map().items())
    ports = ([diagram.get_input_port(i).get_name() for i in range(diagram.num_input_ports())],
             [diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())])
    return connections, ports


def test_the_default_force_law_is_the_papers_force_loop_unchanged():
    s = quiet_scenario(name="Short")
    default = MakeSmoothController(s)
    explicit = MakeSmoothController(s, force_law=MakeForceLoop)
    assert isinstance(default.GetSubsystemByName("force_loop"), ForceLoop)
    # The same blocks, connected the same way, and the same exported ports.
    assert _Wiring(default) == _Wiring(explicit)
    assert len(_Wiring(default)[0]) > 40
    # The same ports as before the hook (the baselines' test holds them equal).
    assert not default.HasInputPort("F_final") and not default.HasInputPort("speed_scale")


def test_a_custom_force_law_is_wired_in_the_force_loops_place():
    s = quiet_scenario(name="Short")
    controller = MakeSmoothController(s, force_law=lambda scenario: ConstantLaw())
    law = controller.GetSubsystemByName("force_loop")
    assert isinstance(law, ConstantLaw)
    context = _EvalController(controller, StartPose(s))
    assert controller.GetOutputPort("F_cmd").Eval(context)[0] == 42.0
    assert controller.GetOutputPort("F_d").Eval(context)[0] == 11.0
    law_context = law.GetMyContextFromRoot(context)
    for name in FORCE_LAW_INPUTS:
        assert law.GetInputPort(name).HasValue(law_context), name


def test_a_force_law_without_the_force_loops_ports_is_refused_by_name():
    s = quiet_scenario(name="Short")

    def NoVelocity(scenario):
        builder = DiagramBuilder()
        source = builder.AddSystem(ConstantVectorSource([0.0]))
        builder.ExportOutput(source.get_output_port(), "F_d")
        return builder.Build()

    with pytest.raises(ValueError, match="t_impact"):
        MakeSmoothController(s, force_law=NoVelocity)
    with pytest.raises(ValueError, match="F_final"):
        MakeSmoothController(s, force_law=lambda scenario: ConstantLaw(), runtime_inputs=True)
