"""Inverse kinematics of the tool on the wall: start poses, and the path checked before a run.

``StartPose`` is the arm's q(0): the scenario's ``robot.initial_q_deg``, or,
when that is omitted, solved with the disc ``task.start_distance_m`` in
front of the first waypoint, facing the wall the controller knows.
``CheckPathReachable`` walks the whole nominal path (the approach and every
segment between waypoints, the disc flat on the wall) with the safety
supervisor's joint-position, velocity and torque margins, so a scenario
that loads does not end in one of those trips on its nominal path.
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
    UncompensatedGravity,
    WallFacePose,
)

# The posture the start pose's inverse kinematics is drawn to (elbow up, the
# wrist turned to face a wall in front of the base), [deg].
NOMINAL_Q_DEG = (6.49, -23.81, 0.0, 85.11, 19.33, 19.96, -108.24)
# Beyond the supervisor's own margins, what the check keeps free for the
# run's deviations from the nominal path: joint angle [deg], and the share
# of the velocity and torque limits.
EXTRA_JOINT_MARGIN_DEG = 2.0
HEADROOM = 0.9
# The path is checked at points this far apart [m].
PATH_STEP_M = 0.005
# Above this condition number of the positioning joints' Jacobian the start
# pose counts as singular: Eq. 2 inverts it, and Lambda's condition grows as
# its square (the LWR's nominal start: 2.8; the elbow at 2 deg: 140).
MAX_START_CONDITION = 100.0


def SolveToolOnWall(
    scenario: Scenario,
    p_P: np.ndarray,
    q_guess: np.ndarray | None = None,
    plant_and_handles=None,
) -> np.ndarray | None:
    """Joint positions that put the disc face centre T at ``p_P`` in the wall frame.

    The disc faces the wall the controller knows (Tz = -Pz), its Ty points
    down the wall (-Py, so the camera's lateral offset is known), and the
    locked joint stands at ``robot.locked_joint_angle_deg``.

    Args:
        scenario: Model, wall pose and locked joint.
        p_P: (x, y, z) of T in P [m]; z is the distance from the face.
        q_guess: Initial guess [rad], which the solution stays close to
            (default: ``NOMINAL_Q_DEG``).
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


def _Samples(a: np.ndarray, b: np.ndarray, step: float) -> list[np.ndarray]:
    """Points from a (excluded) to b (included), at most ``step`` apart."""
    n = max(1, int(math.ceil(np.linalg.norm(b - a) / step)))
    return [a + (b - a) * k / n for k in range(1, n + 1)]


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


def CheckPathReachable(scenario: Scenario) -> None:
    """Raises ScenarioError, naming the field, where the nominal path cannot be followed.

    The start pose must suit the run (``CheckStartPose``). Along the
    approach and every segment between waypoints, the disc flat on the wall
    the controller knows, at points ``PATH_STEP_M`` apart: the inverse
    kinematics must exist (continued from the last point); each joint must
    stay ``safety.joint_limit_margin_deg`` + ``EXTRA_JOINT_MARGIN_DEG`` inside
    its position limits (the supervisor's margin, plus room for the run's
    deviations); the joint speeds at the segment's top speed must stay under
    ``HEADROOM`` x ``safety.velocity_limit_fraction`` of the limits; on the
    wall, the additive torques that hold the target force (J^T F, plus the
    tool's gravity if the KUKA controller does not hold it) must stay under
    ``HEADROOM`` x ``safety.torque_limit_fraction`` of the limits.
    """
    CheckStartPose(scenario)
    plant, handles = MakeArmModel(scenario)
    limits = JointLimits(plant, handles.arm)
    f = scenario.safety
    margin = math.radians(f.joint_limit_margin_deg + EXTRA_JOINT_MARGIN_DEG)
    lower, upper = limits["position_lower"] + margin, limits["position_upper"] - margin
    v_max = HEADROOM * f.velocity_limit_fraction * limits["velocity"]
    tau_max = HEADROOM * f.torque_limit_fraction * limits["effort"]
    tool_gravity = None if scenario.driver.compensate_tool_load else UncompensatedGravity(scenario)
    context = plant.CreateDefaultContext()
    X_WP = WallFacePose(scenario.wall)
    n_W = X_WP.rotation().matrix()[:, 2]
    world = plant.world_frame()
    task = scenario.task
    q = StartPose(scenario)
    plant.SetPositions(context, q)
    p0_W = plant.CalcRelativeTransform(context, world, handles.tool_frame).translation()
    start_P = X_WP.inverse().multiply(p0_W)
    # A raster is checked as the waypoints it expands into (its corners).
    waypoints = [np.array([x, y, 0.0]) for x, y in PathWaypoints(task)]
    path_field = PathField(scenario)
    legs = [("the approach from the start pose to waypoint 0", "robot.initial_q_deg"
             if scenario.robot.initial_q_deg is not None else "task.start_distance_m",
             start_P, waypoints[0], task.approach_speed_m_per_s, False)]
    legs += [(f"between waypoints {i} and {i + 1}", path_field, waypoints[i],
              waypoints[i + 1], task.v_max_m_per_s, True) for i in range(len(waypoints) - 1)]
    if len(waypoints) == 1:
        legs.append(("at waypoint 0", path_field, waypoints[0], waypoints[0],
                     task.v_max_m_per_s, True))
    for what, field_name, a, b, speed, on_wall in legs:
        points = _Samples(a, b, PATH_STEP_M) if np.linalg.norm(b - a) > 0 else [b]
        step = np.linalg.norm(b - a) / len(points)
        for p_P in points:
            where = f"{what}, at ({p_P[0]:.3f}, {p_P[1]:.3f}) on the wall"
            q_next = SolveToolOnWall(scenario, p_P, q, (plant, handles))
            if q_next is None:
                field = path_field if on_wall else field_name
                raise ScenarioError(
                    f"scenario field '{field}': {where} is out of the arm's reach with the disc "
                    "facing the wall")
            outside = np.flatnonzero((q_next < lower) | (q_next > upper))
            if outside.size:
                j = int(outside[0])
                limit = limits["position_upper"][j] if q_next[j] > upper[j] else \
                    limits["position_lower"][j]
                raise ScenarioError(
                    f"scenario field '{field_name}': {where}, joint {j + 1} reaches "
                    f"{math.degrees(q_next[j]):.1f} deg, within safety.joint_limit_margin_deg "
                    f"({f.joint_limit_margin_deg:g} deg) + {EXTRA_JOINT_MARGIN_DEG:g} deg of its "
                    f"limit ({math.degrees(limit):.0f} deg)")
            if step > 0:
                qdot = np.abs(q_next - q) / step * speed
                fast = np.flatnonzero(qdot > v_max)
                if fast.size:
                    j = int(fast[0])
                    raise ScenarioError(
                        f"scenario field '{field_name}': {where}, joint {j + 1} turns at "
                        f"{math.degrees(qdot[j]):.0f} deg/s at {speed} m/s, above "
                        f"{HEADROOM:g} x safety.velocity_limit_fraction of its limit "
                        f"({math.degrees(limits['velocity'][j]):.0f} deg/s)")
            q = q_next
            if not on_wall:
                continue
            plant.SetPositions(context, q)
            J = plant.CalcJacobianTranslationalVelocity(
                context, JacobianWrtVariable.kV, handles.tool_frame, np.zeros(3), world, world)
            # The arm pushes the wall with F along -n, and holds the tool's
            # weight unless the KUKA controller does.
            tau = J.T @ (-task.force_N * n_W)
            if tool_gravity is not None:
                tau += tool_gravity.tau(plant, context)
            over = np.flatnonzero(np.abs(tau) > tau_max)
            if over.size:
                j = int(over[0])
                raise ScenarioError(
                    f"scenario field 'task.force_N': {task.force_N} N {where} needs "
                    f"{abs(tau[j]):.0f} N.m on joint {j + 1}, above {HEADROOM:g} x "
                    f"safety.torque_limit_fraction of its limit "
                    f"({limits['effort'][j]:.0f} N.m)")
