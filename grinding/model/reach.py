"""What the scenario's nominal path asks of the arm, checked before a run.

``CheckPathReachable`` walks the whole nominal path (the approach and every
segment between waypoints, the disc flat on the wall) with the safety
supervisor's joint-position, velocity and torque margins, so a scenario
that loads does not end in one of those trips on its nominal path. The
torques are the ones the controller adds: the arm's own gravity is the KUKA
controller's (``ArmModel``'s gravity is the part it leaves to us).
``CheckWristHoldsTheForce`` checks that the compliant wrist, pushed along
its tool by the target force, does not let the disc roll over on a soft wall.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from grinding.config import PathWaypoints, Scenario, ScenarioError
from grinding.model.arm_model import ArmModel
from grinding.model.cell_model import ContactTiltStiffness, WallFacePose, WristToDiscFace
from grinding.model.kinematics import CheckStartPose, PathField, SolveToolOnWall, StartPose

# Beyond the supervisor's own margins, what the check keeps free for the
# run's deviations from the nominal path: joint angle [deg], and the share
# of the velocity and torque limits.
EXTRA_JOINT_MARGIN_DEG = 2.0
HEADROOM = 0.9
# CheckWristHoldsTheForce's rule, measured: k_i + WALL_TILT_SHARE x the contact's
# tilt stiffness >= TILT_MARGIN x N L.
TILT_MARGIN = 0.78
WALL_TILT_SHARE = 0.15
# The path is checked at points this far apart [m].
PATH_STEP_M = 0.005
# Joint 6 this close to 0 [deg] puts the wrist at its singularity (joints 5
# and 7 aligned): where the check fails there, that is the reason given.
WRIST_SINGULARITY_DEG = 10.0
# The joints (0-based) that swing about the aligned axes there: 5 and 7.
_WRIST_ROLLS = (4, 6)
# What CheckPathReachable's singularity error tries (field, change from the
# scenario's value) to move the path away from the wrist's singularity.
_SINGULARITY_CHANGES = (
    ("robot.locked_joint_angle_deg", 20.0), ("robot.locked_joint_angle_deg", -20.0),
    ("wall.pitch_deg", 2.0), ("wall.pitch_deg", -2.0),
    ("wall.yaw_deg", 5.0), ("wall.yaw_deg", -5.0),
    ("wall.lateral_m", 0.1), ("wall.lateral_m", -0.1),
)


def _NearWristSingularity(q: np.ndarray) -> bool:
    """Whether joint 6 is within WRIST_SINGULARITY_DEG of 0 (joints 5 and 7 aligned)."""
    return abs(math.degrees(float(q[5]))) < WRIST_SINGULARITY_DEG


def _Changed(scenario: Scenario, field_name: str, delta: float) -> tuple[Scenario, float]:
    """The scenario with ``field_name`` (section.field) moved by ``delta``, and its new value."""
    section, name = field_name.split(".")
    part = getattr(scenario, section)
    value = getattr(part, name) + delta
    return dataclasses.replace(scenario, **{section: dataclasses.replace(part, **{name: value})}), \
        value


def _IsReachableThere(scenario: Scenario, p_P: np.ndarray, q: np.ndarray, model) -> bool:
    """Whether the disc can face the wall at ``p_P`` with the wrist on either side of its
    singularity (from q, and from q with the wrist flipped: q5 and q7 half a turn, q6 negated),
    its roll free."""
    flipped = q.copy()
    flipped[4] -= math.copysign(math.pi, flipped[4])
    flipped[5] = -flipped[5]
    flipped[6] -= math.copysign(math.pi, flipped[6])
    return any(SolveToolOnWall(scenario, p_P, guess, model) is not None
               for guess in (q, flipped))


def _WristSingularity(scenario: Scenario, field_name: str, where: str, p_P: np.ndarray,
                      q: np.ndarray, model, suggest: bool) -> ScenarioError:
    """The error for a path through the wrist's singularity, with the changes that pass.

    Each change of ``_SINGULARITY_CHANGES`` is checked with the whole path
    (``CheckPathReachable``); the error names those that pass, and whether
    the point itself is in reach (:func:`_IsReachableThere`).
    """
    reach = (", not out of reach (the disc faces the wall there with the wrist flipped)"
             if _IsReachableThere(scenario, p_P, q, model) else "")
    passing = []
    if suggest:
        for name, delta in _SINGULARITY_CHANGES:
            changed, value = _Changed(scenario, name, delta)
            try:
                CheckPathReachable(changed, suggest=False)
            except ScenarioError:
                continue
            passing.append(f"{name}={value:g}")
    fix = f"; of these, {', '.join(passing)} pass" if passing else ""
    return ScenarioError(
        f"scenario field '{field_name}': {where}, the path passes through the wrist's "
        f"singularity{reach}: joint 6 comes to {math.degrees(float(q[5])):.1f} deg (joints 5 "
        "and 7 aligned), where keeping the disc on the wall normal flips the wrist, joint 5 "
        "turning half a turn at once. Change the direction the arm meets the wall from "
        "(wall.yaw_deg, wall.lateral_m), the locked joint's angle "
        f"(robot.locked_joint_angle_deg) or the wall's pitch (wall.pitch_deg){fix}")


def _Samples(a: np.ndarray, b: np.ndarray, step: float) -> list[np.ndarray]:
    """Points from a (excluded) to b (included), at most ``step`` apart."""
    n = max(1, int(math.ceil(np.linalg.norm(b - a) / step)))
    return [a + (b - a) * k / n for k in range(1, n + 1)]


def CheckWristHoldsTheForce(scenario: Scenario) -> None:
    """Raises ScenarioError naming ``gains.k_i_Nm_per_rad`` where the wrist would give way.

    The disc pressed on the wall with the force N, the wrist centre held by
    the position loop, a tilt of the tool about the wrist centre carries the
    face's centre sideways by L per radian (L: the lever from the wrist
    centre to the face, ``WristToDiscFace``), where the wall's push turns it
    further: N L, a column's buckling load, which the wrist's stiffness k_i
    (joint 6's, the wrist's softest about an axis across the disc's) and the
    wall (``ContactTiltStiffness``) resist. On a soft wall the disc then drifts
    toward its rim along the first stroke and rolls over at the next turn
    of the path (a joint_velocity trip). The rule, k_i + WALL_TILT_SHARE x
    the wall's >= TILT_MARGIN x N L, is measured, not derived: on Paper's
    path (c = 0.2) on a wall of 1e5 Pa (24 N.m/rad) at 80 N, k_i = 10, 11,
    13, 14 N.m/rad end in the trip and 15, 16 complete within the bounds;
    at 120 N, 20 ends in it and 24, 25, 40, 80 complete; at 80 N on 3e5 Pa
    and on the paper's 1e6 Pa, k_i = 10 completes (runs by hand;
    benchmarks/robustness.md holds the refusals, 15 at 80 N, 24 at 120 N, 3e5
    and 1e6 Pa).
    """
    lever = WristToDiscFace(scenario)
    k_i, k_wall = scenario.gains.k_i_Nm_per_rad, ContactTiltStiffness(scenario)
    needed = TILT_MARGIN * scenario.task.force_N * lever - WALL_TILT_SHARE * k_wall
    if k_i < needed:
        raise ScenarioError(
            f"scenario field 'gains.k_i_Nm_per_rad': {k_i:g} N.m/rad lets the disc roll toward "
            f"its rim under {scenario.task.force_N:g} N at the {lever:.2f} m lever on this "
            f"wall ({k_wall:.0f} N.m/rad against a tilt); a wrist stiffness of at least "
            f"{math.ceil(needed)} N.m/rad (or a stiffer wall, a smaller force) holds it")


def CheckPathReachable(scenario: Scenario, suggest: bool = True) -> None:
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

    Where the inverse kinematics fails, or joint 5 or 7 runs into its limit
    or its speed limit, with joint 6 within ``WRIST_SINGULARITY_DEG`` of 0,
    the cause is the wrist's singularity, not the reach: joints 5 and 7 are
    then nearly aligned, and keeping the disc on the wall normal past it asks
    joint 5 for half a turn at once (a continuous path cannot flip the
    wrist). The error says so, names the segment, and (``suggest``) tries
    the changes that move the path away from it (:func:`_WristSingularity`).
    """
    CheckStartPose(scenario)
    model = ArmModel(scenario)  # its gravity: the part the KUKA controller leaves to us
    plant, handles = model.plant, model.handles
    bounds = _PathBounds.FromScenario(scenario, model.limits)
    context = plant.CreateDefaultContext()
    q = StartPose(scenario)
    # The wrist's setpoints hold joint 7 at the start pose's angle along the
    # path (with Eq. 14's fixed setpoints, the whole wrist).
    roll = float(q[6])
    path_field = PathField(scenario)
    for what, field_name, a, b, speed, on_wall in _PathLegs(scenario, model, context, q):
        points = _Samples(a, b, PATH_STEP_M) if np.linalg.norm(b - a) > 0 else [b]
        step = np.linalg.norm(b - a) / len(points)
        for p_P in points:
            where = f"{what}, at ({p_P[0]:.3f}, {p_P[1]:.3f}) on the wall"
            q_next = SolveToolOnWall(scenario, p_P, q, (plant, handles), roll_q7=roll)
            if q_next is None and _NearWristSingularity(q):
                raise _WristSingularity(scenario, path_field if on_wall else field_name,
                                        where, p_P, q, (plant, handles), suggest)
            if q_next is None:
                field = path_field if on_wall else field_name
                raise ScenarioError(
                    f"scenario field '{field}': {where} is out of the arm's reach with the disc "
                    "facing the wall")
            singularity = functools.partial(_WristSingularity, scenario, field_name, where, p_P,
                                            q, (plant, handles), suggest)
            _CheckJointPositions(bounds, field_name, where, q, q_next, singularity)
            if step > 0:
                _CheckJointSpeeds(bounds, field_name, where, q, np.abs(q_next - q) / step * speed,
                                  speed, singularity)
            q = q_next
            if on_wall:
                _CheckHoldingTorques(scenario, model, context, bounds, where, q)


@dataclasses.dataclass(frozen=True)
class _PathBounds:
    """What CheckPathReachable holds the path to: the supervisor's margins with room for the
    run (joint positions [rad], speeds [rad/s] and additive torques [N.m]), and the limits."""

    lower: np.ndarray
    upper: np.ndarray
    v_max: np.ndarray
    tau_max: np.ndarray
    limits: dict
    joint_limit_margin_deg: float

    @staticmethod
    def FromScenario(scenario: Scenario, limits: dict) -> _PathBounds:
        f = scenario.safety
        margin = math.radians(f.joint_limit_margin_deg + EXTRA_JOINT_MARGIN_DEG)
        return _PathBounds(
            lower=limits["position_lower"] + margin, upper=limits["position_upper"] - margin,
            v_max=HEADROOM * f.velocity_limit_fraction * limits["velocity"],
            tau_max=HEADROOM * f.torque_limit_fraction * limits["effort"], limits=limits,
            joint_limit_margin_deg=f.joint_limit_margin_deg)


def _PathLegs(scenario: Scenario, model: ArmModel, context, q_start: np.ndarray) -> list:
    """The nominal path's legs: (what, field, start and end in P [m], speed [m/s], on the
    wall), the approach from the start pose first; a raster as its corners."""
    plant, handles, task = model.plant, model.handles, scenario.task
    X_WP = WallFacePose(scenario.wall)
    plant.SetPositions(context, q_start)
    p0_W = plant.CalcRelativeTransform(
        context, plant.world_frame(), handles.tool_frame).translation()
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
    return legs


def _CheckJointPositions(bounds: _PathBounds, field_name: str, where: str, q: np.ndarray,
                         q_next: np.ndarray, singularity: Callable[[], ScenarioError]) -> None:
    """Raises ScenarioError where a joint of ``q_next`` leaves the margins: ``singularity()``
    where that is the wrist singularity's doing (joint 5 or 7, near it at ``q``)."""
    outside = np.flatnonzero((q_next < bounds.lower) | (q_next > bounds.upper))
    if outside.size and int(outside[0]) in _WRIST_ROLLS and _NearWristSingularity(q):
        raise singularity()
    if outside.size:
        j = int(outside[0])
        limits = bounds.limits
        limit = limits["position_upper"][j] if q_next[j] > bounds.upper[j] else \
            limits["position_lower"][j]
        raise ScenarioError(
            f"scenario field '{field_name}': {where}, joint {j + 1} reaches "
            f"{math.degrees(q_next[j]):.1f} deg, within safety.joint_limit_margin_deg "
            f"({bounds.joint_limit_margin_deg:g} deg) + {EXTRA_JOINT_MARGIN_DEG:g} deg of its "
            f"limit ({math.degrees(limit):.0f} deg)")


def _CheckJointSpeeds(bounds: _PathBounds, field_name: str, where: str, q: np.ndarray,
                      qdot: np.ndarray, speed: float,
                      singularity: Callable[[], ScenarioError]) -> None:
    """Raises ScenarioError where a joint speed ``qdot`` [rad/s] at the leg's ``speed`` [m/s]
    is over the bound: ``singularity()`` where that is the wrist singularity's doing."""
    fast = np.flatnonzero(qdot > bounds.v_max)
    if fast.size and int(fast[0]) in _WRIST_ROLLS and _NearWristSingularity(q):
        raise singularity()
    if fast.size:
        j = int(fast[0])
        raise ScenarioError(
            f"scenario field '{field_name}': {where}, joint {j + 1} turns at "
            f"{math.degrees(qdot[j]):.0f} deg/s at {speed} m/s, above "
            f"{HEADROOM:g} x safety.velocity_limit_fraction of its limit "
            f"({math.degrees(bounds.limits['velocity'][j]):.0f} deg/s)")


def _CheckHoldingTorques(scenario: Scenario, model: ArmModel, context, bounds: _PathBounds,
                         where: str, q: np.ndarray) -> None:
    """Raises ScenarioError, naming ``task.force_N``, where pressing the wall at ``q`` needs
    additive torques over the bound."""
    plant, handles, task = model.plant, model.handles, scenario.task
    n_W = WallFacePose(scenario.wall).rotation().matrix()[:, 2]
    world = plant.world_frame()
    plant.SetPositions(context, q)
    J = plant.CalcJacobianTranslationalVelocity(
        context, JacobianWrtVariable.kV, handles.tool_frame, np.zeros(3), world, world)
    # The arm pushes the wall with F along -n, and holds the tool's
    # weight unless the KUKA controller does.
    tau = J.T @ (-task.force_N * n_W) + model.UncompensatedGravity(context)
    over = np.flatnonzero(np.abs(tau) > bounds.tau_max)
    if over.size:
        j = int(over[0])
        raise ScenarioError(
            f"scenario field 'task.force_N': {task.force_N} N {where} needs "
            f"{abs(tau[j]):.0f} N.m on joint {j + 1}, above {HEADROOM:g} x "
            f"safety.torque_limit_fraction of its limit "
            f"({bounds.limits['effort'][j]:.0f} N.m)")
