"""Inverse kinematics of the tool on the wall: reachability and initial poses."""

from __future__ import annotations

import numpy as np
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.solvers import Solve

from grinding.config import Scenario, ScenarioError
from grinding.model.arm_model import ArmModel
from grinding.model.cell_model import MakeArmModel, WallFacePose


def SolveToolOnWall(
    scenario: Scenario,
    p_P: np.ndarray,
    q_guess: np.ndarray | None = None,
    plant_and_handles=None,
) -> np.ndarray | None:
    """Joint positions that put the disc face centre T at ``p_P`` in the wall frame.

    The disc faces the wall (Tz = -Pz), its Ty points down the wall (-Py, so
    the camera's lateral offset is known), and the locked joint keeps its
    initial angle.

    Args:
        scenario: Model, wall pose and locked joint.
        p_P: (x, y, z) of T in P [m]; z is the distance from the face.
        q_guess: Initial guess [rad] (default: the scenario's initial pose).
        plant_and_handles: A (plant, handles) pair from ``MakeArmModel`` to reuse.

    Returns:
        q [rad] within the joint limits, or None if no solution was found.
    """
    plant, handles = plant_and_handles or MakeArmModel(scenario)
    X_WP = WallFacePose(scenario.wall)
    p_W = X_WP.multiply(np.asarray(p_P, float))
    R_WP = X_WP.rotation()
    ik = InverseKinematics(plant)
    q = ik.q()
    world = plant.world_frame()
    ik.AddPositionConstraint(handles.tool_frame, np.zeros(3), world, p_W, p_W)
    ik.AddAngleBetweenVectorsConstraint(world, -R_WP.matrix()[:, 2], handles.tool_frame,
                                        [0.0, 0.0, 1.0], 0.0, 1e-6)
    ik.AddAngleBetweenVectorsConstraint(world, -R_WP.matrix()[:, 1], handles.tool_frame,
                                        [0.0, 1.0, 0.0], 0.0, 1e-6)
    prog = ik.prog()
    locked = scenario.robot.locked_joint - 1
    q_locked = np.radians(scenario.robot.initial_q_deg[locked])
    prog.AddBoundingBoxConstraint(q_locked, q_locked, q[locked])
    guess = np.radians(scenario.robot.initial_q_deg) if q_guess is None else q_guess
    prog.AddQuadraticErrorCost(np.eye(7), guess, q)
    prog.SetInitialGuess(q, guess)
    result = Solve(prog)
    if not result.is_success():
        return None
    return result.GetSolution(q)


def CheckPathReachable(scenario: Scenario) -> None:
    """Raises ScenarioError naming the first waypoint the disc cannot reach.

    Each waypoint is checked on the wall face with the joint limits, and the
    joint torques needed to hold the target force there (tau = J^T F, plus
    the tool's gravity if the KUKA controller does not compensate it) must
    stay within the torque limits.
    """
    model = ArmModel(scenario)  # its gravity: the part the KUKA controller leaves to us
    plant, handles, limits = model.plant, model.handles, model.limits
    context = plant.CreateDefaultContext()
    X_WP = WallFacePose(scenario.wall)
    n_W = X_WP.rotation().matrix()[:, 2]
    world = plant.world_frame()
    q = None
    for i, (x, y) in enumerate(scenario.task.waypoints_m):
        q = SolveToolOnWall(scenario, [x, y, 0.0], q, (plant, handles))
        if q is None:
            raise ScenarioError(
                f"scenario field 'task.waypoints_m[{i}]': ({x}, {y}) on the wall is out "
                "of the arm's reach with the disc flat on the wall"
            )
        plant.SetPositions(context, q)
        J = plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, handles.tool_frame, np.zeros(3), world, world)
        # The arm pushes the wall with F along -n, and holds the tool's weight
        # unless the KUKA controller does.
        tau = J.T @ (-scenario.task.force_N * n_W) + model.UncompensatedGravity(context)
        over = np.flatnonzero(np.abs(tau) > limits["effort"])
        if over.size:
            j = int(over[0])
            raise ScenarioError(
                f"scenario field 'task.force_N': {scenario.task.force_N} N at waypoint "
                f"{i} needs {abs(tau[j]):.0f} N.m on joint {j + 1} (limit "
                f"{limits['effort'][j]:.0f} N.m)"
            )

