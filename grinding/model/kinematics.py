"""Inverse kinematics of the tool on the wall, and the start pose.

``SolveToolOnWall`` puts the disc flat on the wall at a point of it.
``StartPose`` is the arm's q(0): the scenario's ``robot.initial_q_deg``, or,
when that is omitted, solved with the disc ``task.start_distance_m`` in
front of the first waypoint, facing the wall the controller knows;
``CheckStartPose`` says why a start pose does not suit a run. The whole
path is checked in :mod:`grinding.model.reach`.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.math import RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.solvers import Solve

from grinding.config import PathWaypoints, Scenario, ScenarioError
from grinding.model.cell_model import (
    POSITIONING_JOINTS,
    DesiredToolOrientation,
    DiscWallDistance,
    JointLimits,
    MakeArmModel,
    WallFacePose,
)

# The posture the start pose's inverse kinematics is drawn to (elbow up, the
# wrist turned to face a wall in front of the base), [deg].
NOMINAL_Q_DEG = (6.49, -23.81, 0.0, 85.11, 19.33, 19.96, -108.24)
# Above this condition number of the positioning joints' Jacobian the start
# pose counts as singular: Eq. 2 inverts it, and Lambda's condition grows as
# its square (the LWR's nominal start: 2.8; the elbow at 2 deg: 140).
MAX_START_CONDITION = 100.0


def SolveToolOnWall(
    scenario: Scenario,
    p_P: np.ndarray,
    q_guess: np.ndarray | None = None,
    plant_and_handles=None,
    roll_q7: float | None = None,
) -> np.ndarray | None:
    """Joint positions that put the disc face centre T at ``p_P`` in the wall frame.

    The disc faces the wall the controller knows (Tz = -Pz) and the locked
    joint stands at ``robot.locked_joint_angle_deg``. The roll about the
    disc's axis: Ty down the wall (-Py, so the camera looks up at the
    marker), or with ``roll_q7`` joint 7 at that angle (as the wrist's
    setpoints hold it along the path, grinding.control.wrist_impedance).

    Args:
        scenario: Model, wall pose and locked joint.
        p_P: (x, y, z) of T in P [m]; z is the distance from the face.
        q_guess: Initial guess [rad], which the solution stays close to
            (default: ``NOMINAL_Q_DEG``).
        plant_and_handles: A (plant, handles) pair from ``MakeArmModel`` to reuse.
        roll_q7: Joint 7's angle [rad], instead of the roll constraint.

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
    if roll_q7 is None:
        ik.AddAngleBetweenVectorsConstraint(world, -R_WP.matrix()[:, 1], handles.tool_frame,
                                            [0.0, 1.0, 0.0], 0.0, 1e-6)
    else:
        ik.prog().AddBoundingBoxConstraint(roll_q7, roll_q7, q[6])
    prog = ik.prog()
    locked = scenario.robot.locked_joint - 1
    q_locked = math.radians(scenario.robot.locked_joint_angle_deg)
    prog.AddBoundingBoxConstraint(q_locked, q_locked, q[locked])
    guess = np.radians(NOMINAL_Q_DEG) if q_guess is None else np.asarray(q_guess, float)
    guess = guess.copy()
    guess[locked] = q_locked
    prog.AddQuadraticErrorCost(np.eye(7), guess, q)
    # The solver can stall exactly where the wrist's axes align (q5 = 0 with
    # the arm in the base's vertical plane); a nudged start gets past it.
    for start in (guess, guess + 1e-3, np.radians(NOMINAL_Q_DEG)):
        prog.SetInitialGuess(q, start)
        result = Solve(prog)
        if result.is_success():
            return result.GetSolution(q)
    return None


def _StartPoseKey(scenario: Scenario) -> str:
    """What the start pose depends on, as text (the cache's key)."""
    return repr((scenario.robot, scenario.tool, scenario.wall, PathWaypoints(scenario.task)[0],
                 scenario.task.start_distance_m))


def PathField(scenario: Scenario, first: bool = False) -> str:
    """The scenario field that gives the path (its first point if ``first``), for messages."""
    if scenario.task.raster is not None:
        return "task.raster.origin_m" if first else "task.raster"
    return "task.waypoints_m[0]" if first else "task.waypoints_m"


# Solved start poses by _StartPoseKey: a memo of a pure function of the scenario.
_SOLVED: dict[str, np.ndarray] = {}


def _SolvedStartPose(scenario: Scenario) -> np.ndarray:
    key = _StartPoseKey(scenario)
    if key not in _SOLVED:
        x, y = PathWaypoints(scenario.task)[0]
        first = PathField(scenario, first=True)
        q = SolveToolOnWall(scenario, [x, y, scenario.task.start_distance_m])
        if q is None and SolveToolOnWall(scenario, [x, y, 0.0]) is None:
            raise ScenarioError(
                f"scenario field '{first}': ({x}, {y}) on the wall is out of the "
                "arm's reach with the disc facing the wall")
        if q is None:
            raise ScenarioError(
                f"scenario field 'task.start_distance_m': no start pose puts the disc "
                f"{scenario.task.start_distance_m} m in front of {first} "
                f"({x}, {y}) facing the wall within the joint limits; move the path or give "
                "robot.initial_q_deg")
        if len(_SOLVED) > 64:
            _SOLVED.clear()
        _SOLVED[key] = q
    return _SOLVED[key].copy()


def StartPose(scenario: Scenario) -> np.ndarray:
    """q(0) [rad]: ``robot.initial_q_deg``, or solved when it is omitted (module doc).

    Raises:
        ScenarioError: No start pose can be solved (the message names the field).
    """
    if scenario.robot.initial_q_deg is not None:
        return np.radians(scenario.robot.initial_q_deg)
    return _SolvedStartPose(scenario)


def StartPoseProblem(scenario: Scenario, q0: np.ndarray | None = None,
                     plant_and_handles=None) -> str | None:
    """Why a given start pose does not suit the path (None if it does).

    With ``gains.wrist_setpoint: flat_on_wall`` the wrist's setpoints turn
    the disc to face the wall the controller knows from the first tick, so a
    start pose whose disc is turned away from that by more than
    ``robot.start_pose_tolerance_deg`` would swing the disc (by the lever from
    the wrist centre times the angle) at t = 0.
    """
    if scenario.gains.wrist_setpoint != "flat_on_wall":
        return None
    plant, handles = plant_and_handles or MakeArmModel(scenario)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, StartPose(scenario) if q0 is None else q0)
    R_WT = plant.CalcRelativeTransform(context, plant.world_frame(),
                                       handles.tool_frame).rotation()
    angle = math.degrees(abs(RotationMatrix(DesiredToolOrientation(scenario)).InvertAndCompose(
        R_WT).ToAngleAxis().angle()))
    if angle > scenario.robot.start_pose_tolerance_deg:
        return (f"scenario field 'robot.initial_q_deg': the disc starts turned {angle:.1f} deg "
                "away from facing the wall (robot.start_pose_tolerance_deg "
                f"{scenario.robot.start_pose_tolerance_deg} deg): the wrist would swing it at "
                "t = 0; omit robot.initial_q_deg to solve the start pose")
    return None


def CheckStartPose(scenario: Scenario) -> None:
    """Raises ScenarioError, naming the field, for a start pose the run cannot use.

    The start pose (``StartPose``: given, or solved) must be within the joint
    limits less ``safety.joint_limit_margin_deg`` (else the supervisor holds
    at the first tick), away from the positioning joints' singularity (their
    Jacobian at the wrist centre, inverted by Eq. 2, within
    ``MAX_START_CONDITION``), with the disc in free space in front of the wall
    (farther than ``transition.D_final_m``), and facing it
    (``StartPoseProblem``).
    """
    plant, handles = MakeArmModel(scenario)
    given = scenario.robot.initial_q_deg is not None
    field = "robot.initial_q_deg" if given else "task.start_distance_m"
    q0 = StartPose(scenario)
    q0_deg = np.degrees(q0)
    limits = JointLimits(plant, handles.arm)
    margin = scenario.safety.joint_limit_margin_deg
    lower = np.degrees(limits["position_lower"]) + margin
    upper = np.degrees(limits["position_upper"]) - margin
    for i in np.flatnonzero((q0_deg < lower) | (q0_deg > upper)):
        where = f"robot.initial_q_deg[{i}]" if given else field
        raise ScenarioError(
            f"scenario field '{where}': {q0_deg[i]:g} deg is outside joint {i + 1}'s range "
            f"[{lower[i]:.1f}, {upper[i]:.1f}] deg (its limits less "
            "safety.joint_limit_margin_deg): the start pose is unreachable")
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q0)
    world = plant.world_frame()
    J = plant.CalcJacobianTranslationalVelocity(
        context, JacobianWrtVariable.kV, handles.wrist_frame, np.zeros(3), world, world)
    J = J[:, list(POSITIONING_JOINTS)]
    singular_values = np.linalg.svd(J, compute_uv=False)
    condition = (singular_values[0] / singular_values[-1] if singular_values[-1] > 0
                 else np.inf)
    if not condition <= MAX_START_CONDITION:
        raise ScenarioError(
            f"scenario field '{field}': the start pose is singular: the "
            "positioning joints' (1, 2, 4) Jacobian at the wrist centre has condition "
            f"number {condition:.3g}, above {MAX_START_CONDITION:g} (the elbow, joint 4, "
            "near straight or the wrist centre near joint 1's axis)")
    X_WT = plant.CalcRelativeTransform(context, world, handles.tool_frame)
    X_WP = WallFacePose(scenario.wall)
    D = DiscWallDistance(X_WT.translation(), X_WT.rotation().matrix()[:, 2],
                         scenario.tool.disc_diameter_m / 2, X_WP.translation(),
                         X_WP.rotation().matrix()[:, 2])
    if not D > scenario.transition.D_final_m:
        raise ScenarioError(
            f"scenario field '{field}': the disc starts {D * 1000:.1f} mm from "
            f"the wall (transition.D_final_m: {scenario.transition.D_final_m * 1000:g} mm); "
            "it must start in free space in front of it")
    problem = StartPoseProblem(scenario, q0, (plant, handles))
    if problem is not None:
        raise ScenarioError(problem)
