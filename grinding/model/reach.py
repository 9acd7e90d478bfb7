"""What the scenario's nominal path asks of the arm, checked before a run.

``CheckPathReachable`` walks the whole nominal path (the approach and every
segment between waypoints, the disc flat on the wall) with the safety
supervisor's joint-position, velocity and torque margins, so a scenario
that loads does not end in one of those trips on its nominal path. The
torques are the ones the controller adds: the arm's own gravity is the KUKA
controller's (``ArmModel``'s gravity is the part it leaves to us).
``CheckWristHoldsTheForce`` checks that the compliant wrist, pushed along
its tool by the target force, does not buckle on the wall's compliance.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from grinding.config import PathWaypoints, Scenario, ScenarioError
from grinding.model.arm_model import ArmModel
from grinding.model.cell_model import WallFacePose
from grinding.model.kinematics import CheckStartPose, PathField, SolveToolOnWall, StartPose

# Beyond the supervisor's own margins, what the check keeps free for the
# run's deviations from the nominal path: joint angle [deg], and the share
# of the velocity and torque limits.
EXTRA_JOINT_MARGIN_DEG = 2.0
HEADROOM = 0.9
# The path is checked at points this far apart [m].
PATH_STEP_M = 0.005


def _Samples(a: np.ndarray, b: np.ndarray, step: float) -> list[np.ndarray]:
    """Points from a (excluded) to b (included), at most ``step`` apart."""
    n = max(1, int(math.ceil(np.linalg.norm(b - a) / step)))
    return [a + (b - a) * k / n for k in range(1, n + 1)]


def WristTiltStiffness(scenario: Scenario, lever_m: float) -> tuple[float, float]:
    """(what tilts the disc, what holds it) about the wrist centre [N.m/rad], at task.force_N.

    The disc pressed on the wall with the force N, the wrist centre held by
    the position loop, a tilt theta of the tool about the wrist centre
    carries the face's centre sideways by L theta (L: ``lever_m``, wrist
    centre to face), where the wall's push N turns it further: N L theta,
    a column's buckling load. The process's drag adds a moment of its own
    as the pressure gathers on one side (c N through the same lever,
    across the tilt, ``tool.tangential_force_coefficient``), counted here as
    a further c N L: what tilts is (1 + c) N L. What holds it: the wrist's
    stiffness about joint 6 (k_i; the axis across the disc's, the wrist's
    softest: joint 5 turns the disc's axis by sin q6 of its angle only) and
    the wall's, the pressure field's moment on a tilted face, pi R^4 / 4 per
    unit of the field's pressure per depth, E / h (E the hydroelastic
    modulus, h the field's depth scale: half the wall's thickness, as
    ``grinding.model.cell_model.AddWall`` builds it, or, for a compliant
    disc on a rigid wall, the disc's own modulus over half its thickness).
    The face alone: the rim's side, pressed into a soft wall, holds a
    little more (tested against Drake's field).
    """
    w, tool = scenario.wall, scenario.tool
    R = tool.disc_diameter_m / 2
    if w.hydroelastic == "compliant":
        per_depth = w.hydroelastic_modulus_Pa / (w.size_m[2] / 2)  # [Pa/m]
    else:
        per_depth = tool.disc_hydroelastic_modulus_Pa / (tool.disc_thickness_m / 2)
    k_wall = per_depth * math.pi * R ** 4 / 4
    tilting = (1.0 + tool.tangential_force_coefficient) * scenario.task.force_N * lever_m
    return tilting, scenario.gains.k_i_Nm_per_rad + k_wall


def CheckWristHoldsTheForce(scenario: Scenario) -> None:
    """Raises ScenarioError naming ``gains.k_i_Nm_per_rad`` where the wrist would give way.

    What tilts the disc (WristTiltStiffness, the lever from the start pose)
    must stay under ``HEADROOM`` x what the wrist and the wall hold; beyond
    it the disc rolls toward its rim along the first stroke and the run ends
    in a trip. Measured on Paper's path at 120 N on a wall of 1e5 Pa (what
    tilts: 42 N.m/rad): k_i = 10 and 20 N.m/rad (34 and 44 hold) end in a
    trip, 40 completes within the bounds; 80 N on the same wall with k_i = 10
    (28 against 34) completes within them (benchmarks/robustness.md).
    """
    model = ArmModel(scenario)
    plant, handles = model.plant, model.handles
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, StartPose(scenario))
    world = plant.world_frame()
    lever = float(np.linalg.norm(
        plant.CalcRelativeTransform(context, world, handles.tool_frame).translation()
        - plant.CalcRelativeTransform(context, world, handles.wrist_frame).translation()))
    tilting, holding = WristTiltStiffness(scenario, lever)
    if tilting > HEADROOM * holding:
        k_i = math.ceil(tilting / HEADROOM - (holding - scenario.gains.k_i_Nm_per_rad))
        raise ScenarioError(
            f"scenario field 'gains.k_i_Nm_per_rad': {scenario.task.force_N:g} N at the "
            f"{lever:.2f} m lever tilts the disc with {tilting:.0f} N.m/rad, above {HEADROOM:g} x "
            f"the {holding:.0f} N.m/rad the wrist ({scenario.gains.k_i_Nm_per_rad:g}) and the "
            f"wall hold: the disc would roll toward its rim; a wrist stiffness of at least "
            f"{k_i} N.m/rad (or a stiffer wall, a smaller force) holds it")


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
    model = ArmModel(scenario)  # its gravity: the part the KUKA controller leaves to us
    plant, handles, limits = model.plant, model.handles, model.limits
    f = scenario.safety
    margin = math.radians(f.joint_limit_margin_deg + EXTRA_JOINT_MARGIN_DEG)
    lower, upper = limits["position_lower"] + margin, limits["position_upper"] - margin
    v_max = HEADROOM * f.velocity_limit_fraction * limits["velocity"]
    tau_max = HEADROOM * f.torque_limit_fraction * limits["effort"]
    context = plant.CreateDefaultContext()
    X_WP = WallFacePose(scenario.wall)
    n_W = X_WP.rotation().matrix()[:, 2]
    world = plant.world_frame()
    task = scenario.task
    q = StartPose(scenario)
    # The wrist's setpoints hold joint 7 at the start pose's angle along the
    # path (with Eq. 14's fixed setpoints, the whole wrist).
    roll = float(q[6])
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
            q_next = SolveToolOnWall(scenario, p_P, q, (plant, handles), roll_q7=roll)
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
            tau = J.T @ (-task.force_N * n_W) + model.UncompensatedGravity(context)
            over = np.flatnonzero(np.abs(tau) > tau_max)
            if over.size:
                j = int(over[0])
                raise ScenarioError(
                    f"scenario field 'task.force_N': {task.force_N} N {where} needs "
                    f"{abs(tau[j]):.0f} N.m on joint {j + 1}, above {HEADROOM:g} x "
                    f"safety.torque_limit_fraction of its limit "
                    f"({limits['effort'][j]:.0f} N.m)")
