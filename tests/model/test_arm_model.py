"""grinding.model.arm_model: the controller's arm model and a block's own plant context."""

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import LeafSystem

from grinding.config import LoadScenario
from grinding.model.arm_model import ArmModel, DeclarePlantContext


@pytest.mark.parametrize("dynamics, load, gravity_left, coriolis_left", [
    ("gravity", True, False, "all"), ("gravity", False, True, "all"),
    ("gravity_coriolis", True, False, "none"), ("gravity_coriolis", False, True, "tool")])
def test_the_model_leaves_what_the_kuka_controller_does_not_compensate(
        dynamics, load, gravity_left, coriolis_left):
    model = ArmModel(LoadScenario(overrides=[f"driver.dynamics={dynamics}",
                                             f"driver.compensate_tool_load={str(load).lower()}"]))
    assert (model.gravity_left, model.coriolis_left) == (gravity_left, coriolis_left)
    assert model.plant.num_positions() == 7 and model.limits["effort"].shape == (7,)


def test_the_gravity_left_is_the_tools_weight_through_its_centre_of_mass_jacobian():
    s = LoadScenario(overrides=["driver.compensate_tool_load=false"])
    model = ArmModel(s)
    plant, tool = model.plant, model.handles.tool_instance
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, model.q0)
    world = plant.world_frame()
    J = plant.CalcJacobianCenterOfMassTranslationalVelocity(
        context, [tool], JacobianWrtVariable.kV, world, world)
    weight = plant.CalcTotalMass(context, [tool]) * np.array([0.0, 0.0, -9.81])
    np.testing.assert_allclose(model.UncompensatedGravity(context), -(J.T @ weight), atol=1e-9)
    assert np.abs(model.UncompensatedGravity(context)).max() > 1.0  # [N.m]: not trivially 0
    compensated = ArmModel(LoadScenario())
    c = compensated.plant.CreateDefaultContext()
    compensated.plant.SetPositions(c, model.q0)
    np.testing.assert_allclose(compensated.UncompensatedGravity(c), np.zeros(7), atol=1e-12)


def test_the_arm_only_context_has_no_tool_mass():
    model = ArmModel(LoadScenario())
    plant, tool = model.plant, model.handles.tool_instance
    assert plant.CalcTotalMass(plant.CreateDefaultContext(), [tool]) > 1.0
    assert plant.CalcTotalMass(model.CreateArmOnlyContext(), [tool]) == 0.0


class _Block(LeafSystem):
    def __init__(self, plant):
        super().__init__()
        self.entry = DeclarePlantContext(self, plant, "workspace")


def test_each_context_of_a_block_has_its_own_plant_context():
    model = ArmModel(LoadScenario())
    block = _Block(model.plant)
    a, b = block.CreateDefaultContext(), block.CreateDefaultContext()
    pa, pb = block.entry.Eval(a), block.entry.Eval(b)
    assert pa is not pb and pa is block.entry.Eval(a)  # kept with its Context
    model.plant.SetPositions(pa, np.full(7, 0.3))
    np.testing.assert_array_equal(model.plant.GetPositions(pb), np.zeros(7))
    copied = a.Clone()
    np.testing.assert_array_equal(model.plant.GetPositions(block.entry.Eval(copied)),
                                  np.full(7, 0.3))  # deep-copied with the Context
