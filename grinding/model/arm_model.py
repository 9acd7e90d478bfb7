"""The controller's arm model (one MultibodyPlant per controller) and a block's plant context.

:class:`ArmModel` is built once per controller (``MakeController``) and
passed to every block that needs the arm's kinematics or dynamics, as
Drake's ``JointStiffnessController(plant, kp, kd)`` takes its plant: the
arm, the F/T sensor and the tool, no wall, no geometry. It also knows what
the KUKA controller's f_dynamics compensates (``driver.dynamics``,
``driver.compensate_tool_load``), so the controller's mu (Eq. 3-5) supplies
exactly the rest.

:func:`DeclarePlantContext` gives a block the plant's context as a cache
entry of the block's own Context, so one system evaluated in two Contexts
gives two independent answers.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import LeafSystem, ValueProducer

from grinding.config import Scenario
from grinding.model.cell_model import ARM_JOINTS, AddArm, AddTool, JointLimits
from grinding.model.kinematics import StartPose

WRIST_BASE_JOINT = "lwr_joint_5"  # its parent frame B (on link 4) is the wrist's base
FLANGE_LINK = "lwr_link_7"


def DeclarePlantContext(system: LeafSystem, plant: MultibodyPlant, description: str = "plant",
                        make_context=None):
    """Declares the plant's context as a cache entry of ``system``'s Context; returns it.

    Each Context of ``system`` gets its own plant context (allocated with the
    Context, deep-copied with it), never a Python attribute of the system:
    two Contexts of one system never share it. It is the block's workspace:
    the block's one callback per tick sets the measured q (and v) into it
    and computes what it needs (``entry.Eval(context)`` returns it). Drake's
    JointStiffnessController keeps the same cache entry with the state input
    as its prerequisite, which costs C++ nothing; in Python that would be a
    second callback per tick, so here the entry has no prerequisite (it is
    never recomputed) and the callback that uses it sets it first.

    Args:
        system: The block.
        plant: The model's plant.
        description: The cache entry's name.
        make_context: Makes each new plant context (default the plant's
            default context; e.g. ``ArmModel.CreateArmOnlyContext``).
    """
    make = plant.CreateDefaultContext if make_context is None else make_context
    return system.DeclareCacheEntry(
        description,
        ValueProducer(allocate=lambda: Value[object](make()), calc=_Nothing),
        prerequisites_of_calc={system.nothing_ticket()})


def _Nothing(context, value) -> None:
    """The workspace's calculation: none (the block sets it before each use)."""


class ArmModel:
    """The controller's model of the LWR 4+ with its F/T sensor and tool.

    Gravity is enabled only on what the KUKA controller leaves to us: never
    the arm (its f_dynamics always holds it), the tool when its load data is
    not entered (``driver.compensate_tool_load`` false). So the plant's
    ``CalcGravityGeneralizedForces`` is minus Eq. 5's g at once.

    ``coriolis_left`` says which part of the Coriolis and centrifugal
    torques c(q, qdot) the controller supplies: "all" (f_dynamics is gravity
    only, ``driver.dynamics: gravity``), "none" (f_dynamics has them,
    ``gravity_coriolis``, for the whole tool's load data) or "tool" (it has
    them for the arm alone: c minus the arm's, from a context of this plant
    whose tool bodies have no inertia, :meth:`CreateArmOnlyContext`).

    Attributes:
        plant: The finalized continuous MultibodyPlant.
        handles: Its frames and bodies (``grinding.model.cell_model.CellHandles``).
        limits: ``JointLimits`` of the 7 joints.
        wrist_base_frame: B, joint 5's parent frame on link 4 (the wrist's base).
        link7: The flange link (joints 5-7's output).
        gravity_left: Whether the controller holds the tool's weight.
        coriolis_left: "all", "none" or "tool" (above).
        q0: The start pose q(0) [rad] (``grinding.model.kinematics.StartPose``).
    """

    def __init__(self, scenario: Scenario):
        d = scenario.driver
        plant = MultibodyPlant(0.0)
        arm = AddArm(plant, scenario)
        handles = AddTool(plant, scenario, arm, with_geometry=False)
        plant.set_gravity_enabled(arm, False)
        if d.compensate_tool_load:
            plant.set_gravity_enabled(handles.tool_instance, False)
        plant.Finalize()
        self.plant = plant
        self.handles = handles
        self.limits = JointLimits(plant, arm)
        self.wrist_base_frame = plant.GetJointByName(WRIST_BASE_JOINT, arm).frame_on_parent()
        self.link7 = plant.GetBodyByName(FLANGE_LINK, arm)
        self.gravity_left = not d.compensate_tool_load
        if d.dynamics == "gravity":
            self.coriolis_left = "all"
        else:
            self.coriolis_left = "none" if d.compensate_tool_load else "tool"
        self.q0 = StartPose(scenario)
        assert plant.num_positions() == len(ARM_JOINTS)

    def CreateArmOnlyContext(self):
        """A context of the plant whose tool bodies have no mass: the arm's dynamics alone."""
        context = self.plant.CreateDefaultContext()
        for index in self.plant.GetBodyIndices(self.handles.tool_instance):
            self.plant.get_body(index).SetSpatialInertiaInBodyFrame(context,
                                                                   SpatialInertia.Zero())
        return context

    def UncompensatedGravity(self, context) -> np.ndarray:
        """Eq. 5's g: the gravity torque the KUKA controller leaves to us [N.m], 7 joints.

        Zero when it compensates the tool's weight too.
        """
        return -self.plant.CalcGravityGeneralizedForces(context)
