"""Validation of a scenario: every value that can be checked without a plant.

Each check names the offending field and value in a one-line
:class:`ScenarioError`.
"""

from __future__ import annotations

import ipaddress
import math
import re
import urllib.parse

import numpy as np

from grinding.config import lwr4plus
from grinding.config.scenario import (
    DRIVER_DYNAMICS,
    ContactThreshold,
    FilteredSensorNoise,
    PathWaypoints,
    RasterWaypoints,
    Scenario,
    ScenarioError,
    TouchForce,
)

# Characters that str.splitlines() breaks a line at.
_LINE_BREAKS = re.compile("[\n\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029]")


def OneLine(text: str) -> str:
    """``text`` with its line breaks escaped (as repr shows them): one line."""
    return _LINE_BREAKS.sub(lambda m: repr(m.group())[1:-1], text)


def _require(ok: bool, field_name: str, message: str) -> None:
    if not ok:
        raise ScenarioError(OneLine(f"scenario field '{field_name}': {message}"))


def _positive(value: float, field_name: str) -> None:
    _require(
        math.isfinite(value) and value > 0, field_name, f"must be > 0, got {value}"
    )


def _non_negative(value: float, field_name: str) -> None:
    _require(
        math.isfinite(value) and value >= 0, field_name, f"must be >= 0, got {value}"
    )


def _finite_list(values, n: int | None, field_name: str) -> None:
    ok = all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)
    _require(ok, field_name, f"must hold finite numbers, got {values}")
    if n is not None:
        _require(len(values) == n, field_name, f"must hold {n} numbers, got {len(values)}")


def Ipv4Problem(text: str, interface: bool) -> str | None:
    """Why ``text`` is not an IPv4 address the FRI bridge can use, or None.

    Args:
        text: Dotted-quad notation, e.g. 192.168.0.20.
        interface: True for an address to listen on (0.0.0.0, every
            interface, allowed); False for a host to hear from (one unicast
            host only).
    """
    try:
        address = ipaddress.IPv4Address(str(text).strip())
    except ValueError:
        return f"must be an IPv4 address such as 192.168.0.20, got '{text}'"
    if interface:
        if address.is_multicast or str(address) == "255.255.255.255":
            return f"must be a local interface's address (or 0.0.0.0), got {address}"
    elif address.is_unspecified or address.is_multicast or str(address) == "255.255.255.255":
        return f"must name one host (not {address})"
    return None


def LcmUrlProblem(url: str, allow_network: bool) -> str | None:
    """Why an LCM URL may not be used, or None.

    ``memq://`` stays in the process. ``udpm://GROUP:PORT?ttl=N`` is LCM's
    UDP multicast: with TTL 0 (LCM's default) its packets never leave this
    machine; a TTL above 0 puts the bus, and with it the arm's commands, on
    the network, so it needs ``allow_network`` (``hardware.allow_network_lcm``).
    Any other provider (``tcpq://``, ...) reaches beyond this machine too.
    """
    text = str(url).strip()
    scheme, sep, _ = text.partition("://")
    if not sep:
        return f"must be an LCM URL such as memq:// or udpm://239.255.76.67:7667?ttl=0, got '{url}'"
    if scheme == "memq":
        return None
    if scheme != "udpm":
        return None if allow_network else (
            f"the LCM provider '{scheme}://' may reach beyond this machine; use memq:// or "
            "udpm://...?ttl=0, or set hardware.allow_network_lcm: true")
    parsed = urllib.parse.urlsplit(text)
    try:
        group = ipaddress.IPv4Address(parsed.hostname or "")
        port = parsed.port
    except ValueError:
        return f"'{url}' is not udpm://GROUP:PORT with an IPv4 multicast group"
    if not group.is_multicast or port is None:
        return f"'{url}' is not udpm://GROUP:PORT with an IPv4 multicast group"
    query = urllib.parse.parse_qs(parsed.query)
    ttl_text = query.get("ttl", ["0"])[-1]
    try:
        ttl = int(ttl_text)
    except ValueError:
        return f"the multicast TTL must be an integer, got '{ttl_text}'"
    if ttl < 0 or ttl > 255:
        return f"the multicast TTL must be 0..255, got {ttl}"
    if ttl > 0 and not allow_network:
        return (f"multicast TTL {ttl} puts the bus (the arm's commands) on the network beyond "
                "this machine; use ttl=0, or set hardware.allow_network_lcm: true")
    return None


def ValidateScenario(s: Scenario) -> None:
    """Checks every value of a scenario that can be checked without a plant.

    Raises:
        ScenarioError: For the first invalid value, naming its field.
    """
    _require(1 <= s.robot.locked_joint <= 7, "robot.locked_joint", "must be 1..7")
    _require(math.isfinite(s.robot.locked_joint_angle_deg), "robot.locked_joint_angle_deg",
             f"must be finite, got {s.robot.locked_joint_angle_deg}")
    _non_negative(s.robot.start_pose_tolerance_deg, "robot.start_pose_tolerance_deg")
    if s.robot.initial_q_deg is not None:
        _finite_list(s.robot.initial_q_deg, 7, "robot.initial_q_deg")
        lock = s.robot.locked_joint - 1
        _require(abs(s.robot.initial_q_deg[lock] - s.robot.locked_joint_angle_deg) < 1e-6,
                 f"robot.initial_q_deg[{lock}]",
                 f"the locked joint E1 starts at {s.robot.initial_q_deg[lock]} deg, but "
                 f"robot.locked_joint_angle_deg holds it at {s.robot.locked_joint_angle_deg} deg")
    _require(
        s.robot.lock_mode in ("stiff", "weld"),
        "robot.lock_mode",
        f"must be 'stiff' or 'weld', got '{s.robot.lock_mode}'",
    )
    _require(
        s.robot.lock_mode != "weld" or s.plant.discrete_contact_approximation == "sap",
        "robot.lock_mode",
        "'weld' locks the joint in the plant, which needs "
        "plant.discrete_contact_approximation: sap",
    )
    _require(
        s.driver.dynamics in DRIVER_DYNAMICS,
        "driver.dynamics",
        f"must be one of {', '.join(DRIVER_DYNAMICS)}, got '{s.driver.dynamics}'",
    )
    _require(
        not isinstance(s.seed, bool) and isinstance(s.seed, int) and 0 <= s.seed < 2**32,
        "seed", f"must be an integer in [0, 2^32), got {s.seed!r}",
    )
    _positive(s.robot.locked_joint_stiffness_Nm_per_rad, "robot.locked_joint_stiffness_Nm_per_rad")
    _non_negative(s.robot.locked_joint_damping, "robot.locked_joint_damping")
    _finite_list(s.robot.joint_friction_Nms_per_rad, 7, "robot.joint_friction_Nms_per_rad")
    for i, c in enumerate(s.robot.joint_friction_Nms_per_rad):
        _non_negative(c, f"robot.joint_friction_Nms_per_rad[{i}]")

    t = s.tool
    for name in (
        "ft_sensor_mass_kg", "ft_sensor_length_m", "spindle_mass_kg", "spindle_com_m",
        "spindle_radius_m", "tool_length_m", "disc_diameter_m", "disc_thickness_m",
        "disc_mass_kg", "disc_hydroelastic_modulus_Pa", "disc_resolution_hint_m",
        "disc_relaxation_time_s",
    ):
        _positive(getattr(t, name), f"tool.{name}")
    for name in ("disc_dissipation_s_per_m", "disc_friction", "tangential_force_coefficient"):
        _non_negative(getattr(t, name), f"tool.{name}")
    _require(math.isfinite(t.spindle_rpm), "tool.spindle_rpm", "must be finite")
    _require(
        t.disc_thickness_m < t.tool_length_m, "tool.disc_thickness_m",
        "must be shorter than tool.tool_length_m",
    )

    _positive(s.ft_sensor.rate_hz, "ft_sensor.rate_hz")
    _non_negative(s.ft_sensor.force_noise_std_N, "ft_sensor.force_noise_std_N")
    _non_negative(s.ft_sensor.torque_noise_std_Nm, "ft_sensor.torque_noise_std_Nm")
    _finite_list(s.ft_sensor.vibration_force_N, None, "ft_sensor.vibration_force_N")
    for i, a in enumerate(s.ft_sensor.vibration_force_N):
        _non_negative(a, f"ft_sensor.vibration_force_N[{i}]")

    c = s.camera
    _positive(c.rate_hz, "camera.rate_hz")
    _require(c.width >= 16 and c.height >= 16, "camera.width", "image must be >= 16 px")
    _require(0 < c.fov_y_deg < 170, "camera.fov_y_deg", f"must be in (0, 170), got {c.fov_y_deg}")
    _positive(c.d_m, "camera.d_m")
    _finite_list(c.lateral_offset_m, 2, "camera.lateral_offset_m")
    _finite_list(c.distortion_coefficients, 5, "camera.distortion_coefficients")
    _require(1 <= c.supersampling <= 4, "camera.supersampling",
             f"must be 1..4, got {c.supersampling}")
    _non_negative(c.blur_sigma_px, "camera.blur_sigma_px")
    _non_negative(c.image_noise_std, "camera.image_noise_std")
    _require(c.lighting in ("workshop", "headlight"), "camera.lighting",
             f"must be 'workshop' or 'headlight', got '{c.lighting}'")
    _positive(c.max_measurement_age_s, "camera.max_measurement_age_s")
    _require(c.max_measurement_age_s >= 1.0 / c.rate_hz, "camera.max_measurement_age_s",
             f"must be at least one frame period (1 / camera.rate_hz = {1.0 / c.rate_hz} s)")
    _non_negative(c.lost_marker_near_wall_m, "camera.lost_marker_near_wall_m")
    _require(c.corner_refinement in ("edges", "subpix", "none"), "camera.corner_refinement",
             f"must be 'edges', 'subpix' or 'none', got '{c.corner_refinement}'")
    _require(c.frames_averaged >= 1, "camera.frames_averaged",
             f"must be >= 1, got {c.frames_averaged}")

    w = s.wall
    for name in ("distance_m", "hydroelastic_modulus_Pa", "relaxation_time_s"):
        _positive(getattr(w, name), f"wall.{name}")
    _non_negative(w.dissipation_s_per_m, "wall.dissipation_s_per_m")
    _non_negative(w.friction, "wall.friction")
    _require(abs(w.yaw_deg) < 45, "wall.yaw_deg", f"must be within +-45 deg, got {w.yaw_deg}")
    _require(abs(w.pitch_deg) < 45, "wall.pitch_deg", f"must be within +-45 deg, got {w.pitch_deg}")
    _finite_list(w.size_m, 3, "wall.size_m")
    for i, v in enumerate(w.size_m):
        _positive(v, f"wall.size_m[{i}]")
    _require(
        t.disc_hydroelastic in ("rigid", "compliant"), "tool.disc_hydroelastic",
        f"must be 'rigid' or 'compliant', got '{t.disc_hydroelastic}'",
    )
    _require(
        t.disc_hydroelastic == "compliant" or w.hydroelastic == "compliant",
        "wall.hydroelastic", "a rigid disc needs a compliant wall (Drake has no rigid-rigid "
        "hydroelastic contact)",
    )
    _require(
        w.hydroelastic in ("rigid", "compliant"), "wall.hydroelastic",
        f"must be 'rigid' or 'compliant', got '{w.hydroelastic}'",
    )
    _require(
        t.disc_hydroelastic == "rigid" or w.hydroelastic == "rigid",
        "wall.hydroelastic", "a compliant disc needs a rigid wall (the wall collides as a "
        "half-space, and Drake has no compliant hydroelastic contact with a compliant half-space)",
    )
    dev = s.wall_deviation
    for name in ("yaw_deg", "pitch_deg", "normal_offset_m"):
        _require(math.isfinite(getattr(dev, name)), f"wall_deviation.{name}",
                 f"must be finite, got {getattr(dev, name)}")
    _require(abs(w.yaw_deg + dev.yaw_deg) < 45, "wall_deviation.yaw_deg",
             f"the real wall's yaw ({w.yaw_deg + dev.yaw_deg} deg) must be within +-45 deg")
    _require(abs(w.pitch_deg + dev.pitch_deg) < 45, "wall_deviation.pitch_deg",
             f"the real wall's pitch ({w.pitch_deg + dev.pitch_deg} deg) must be within +-45 deg")
    m = w.marker
    _positive(m.side_m, "wall.marker.side_m")
    _positive(m.thickness_m, "wall.marker.thickness_m")
    _finite_list(m.position_m, 2, "wall.marker.position_m")
    _require(0 <= m.texture_margin_fraction < 0.5, "wall.marker.texture_margin_fraction",
             "must be in [0, 0.5)")
    _require(m.id >= 0, "wall.marker.id", f"must be >= 0, got {m.id}")
    half = np.array(w.size_m[:2]) / 2
    _require(
        bool(np.all(np.abs(m.position_m) + m.side_m / 2 <= half)), "wall.marker.position_m",
        "the marker must lie on the wall face",
    )

    k = s.task
    _positive(k.force_N, "task.force_N")
    _positive(k.ramp_time_s, "task.ramp_time_s")
    _require(
        0 <= k.initial_force_N <= k.force_N, "task.initial_force_N",
        f"must be in [0, task.force_N], got {k.initial_force_N}",
    )
    r = t.disc_diameter_m / 2
    _require((k.waypoints_m is None) != (k.raster is None), "task.raster" if k.raster is not None
             else "task.waypoints_m", "give exactly one of task.waypoints_m and task.raster "
             "(a scenario deriving from one with waypoints sets task.waypoints_m: null)")
    if k.raster is None:
        _require(len(k.waypoints_m) >= 1, "task.waypoints_m", "needs at least one waypoint")
        for i, p in enumerate(k.waypoints_m):
            _finite_list(p, 2, f"task.waypoints_m[{i}]")
            _require(
                bool(np.all(np.abs(p) + r <= half)), f"task.waypoints_m[{i}]",
                f"{p} puts the disc off the wall face (half size {half.tolist()} m)",
            )
    else:
        _validate_raster(k.raster, r, half)
    for name in ("v_max_m_per_s", "a_max_m_per_s2", "j_max_m_per_s3", "approach_speed_m_per_s"):
        _positive(getattr(k, name), f"task.{name}")
    _non_negative(k.approach_overtravel_m, "task.approach_overtravel_m")
    _require(math.isfinite(k.start_distance_m) and k.start_distance_m > s.transition.D_final_m,
             "task.start_distance_m",
             f"must be beyond transition.D_final_m ({s.transition.D_final_m} m), "
             f"got {k.start_distance_m}")
    _non_negative(k.dwell_s, "task.dwell_s")

    tr = s.transition
    _require(
        0 < tr.S_f_final < 1, "transition.S_f_final", f"must be in (0, 1), got {tr.S_f_final}"
    )
    _non_negative(tr.D_final_m, "transition.D_final_m")
    _require(
        tr.D_final_m < tr.D_initial_m, "transition.D_final_m",
        f"must be < transition.D_initial_m ({tr.D_final_m} >= {tr.D_initial_m})",
    )
    if tr.contact_force_N is not None:
        _positive(tr.contact_force_N, "transition.contact_force_N")
        white, vibration = FilteredSensorNoise(s)
        _require(
            tr.contact_force_N > 5 * white + vibration, "transition.contact_force_N",
            f"{tr.contact_force_N} N must exceed 5 x the filtered force's noise plus its "
            f"vibration ({5 * white:.3f} + {vibration:.3f} N, from ft_sensor and "
            "gains.filter_samples), or the sensor alone latches t_impact; omit it to derive it",
        )

    _non_negative(tr.distance_filter_time_s, "transition.distance_filter_time_s")
    if tr.approach_schedule:
        _positive(tr.contact_speed_m_per_s, "transition.contact_speed_m_per_s")
        _positive(tr.approach_deceleration_m_per_s2, "transition.approach_deceleration_m_per_s2")
        _require(math.isfinite(tr.creep_distance_m) and tr.creep_distance_m >= tr.D_final_m,
                 "transition.creep_distance_m",
                 f"must be >= transition.D_final_m ({tr.D_final_m} m), got {tr.creep_distance_m}")
        for ok, field_name, what in (
                (s.gains.force_ramp_start == "contact", "gains.force_ramp_start",
                 "'contact' (a ramp from S_f reaching 1 would push the creeping disc)"),
                (s.gains.approach_damping, "gains.approach_damping",
                 "true (the damping holds the creep speed)"),
                (s.gains.force_damping_Ns_per_m > 0, "gains.force_damping_Ns_per_m",
                 "> 0 (the damping holds the creep speed)")):
            _require(ok, field_name, f"transition.approach_schedule needs {field_name} {what}")
        touch, D_f = TouchForce(s), s.gains.force_damping_Ns_per_m
        _require(touch < k.force_N, "transition.contact_speed_m_per_s",
                 f"the touch force D_f x {tr.contact_speed_m_per_s} m/s = {touch:g} N must be "
                 f"below task.force_N ({k.force_N:g} N): at most "
                 f"{k.force_N / max(D_f, 1e-12):.2g} m/s")
        felt = 1.25 * ContactThreshold(s)
        _require(touch >= felt, "transition.contact_speed_m_per_s",
                 f"the touch force D_f x {tr.contact_speed_m_per_s} m/s = {touch:g} N must be "
                 f"at least 1.25 x the contact threshold ({felt:.3g} N), or the creeping disc "
                 f"is never felt on the wall: at least {felt / max(D_f, 1e-12):.2g} m/s")

    g = s.gains
    _require(g.force_ramp_start in ("contact", "latch"), "gains.force_ramp_start",
             f"must be 'contact' or 'latch', got '{g.force_ramp_start}'")
    for name in ("K_Pr", "K_Dr", "k_i_Nm_per_rad"):
        _positive(getattr(g, name), f"gains.{name}")
    for name in ("K_PF", "d_i", "force_damping_Ns_per_m"):
        _non_negative(getattr(g, name), f"gains.{name}")
    _require(g.filter_samples >= 1, "gains.filter_samples", "must be >= 1")
    _require(g.wrist_moment_filter_samples >= 0, "gains.wrist_moment_filter_samples",
             "must be >= 0 (0: gains.filter_samples)")
    _require(g.force_feedback in ("matched", "eq7"), "gains.force_feedback",
             f"must be 'matched' or 'eq7', got '{g.force_feedback}'")
    _require(g.position_point in ("disc", "wrist"), "gains.position_point",
             f"must be 'disc' or 'wrist', got '{g.position_point}'")
    _require(g.wrist_setpoint in ("flat_on_wall", "initial"), "gains.wrist_setpoint",
             f"must be 'flat_on_wall' or 'initial', got '{g.wrist_setpoint}'")
    _require(0.0 < g.wrist_moment_compensation_fraction <= 1.0,
             "gains.wrist_moment_compensation_fraction",
             f"must be in (0, 1], got {g.wrist_moment_compensation_fraction}")

    _positive(s.control.rate_hz, "control.rate_hz")
    _non_negative(s.control.distance_noise_std_m, "control.distance_noise_std_m")
    _positive(s.plant.time_step, "plant.time_step")
    _require(
        s.plant.discrete_contact_approximation in ("sap", "lagged", "similar", "tamsi"),
        "plant.discrete_contact_approximation",
        f"unknown solver '{s.plant.discrete_contact_approximation}'",
    )
    control_period = 1.0 / s.control.rate_hz
    ratio = control_period / s.plant.time_step
    _require(
        abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1, "plant.time_step",
        f"the control period {control_period} s must be a multiple of it",
    )
    _non_negative(s.settle_time_s, "settle_time_s")
    _validate_removal(s)
    _validate_baselines(s)
    _validate_hardware(s)
    _validate_safety(s)


def _validate_raster(raster, radius: float, half: np.ndarray) -> None:
    """Checks ``task.raster``: its numbers, and every corner with the disc on the wall face."""
    _finite_list(raster.origin_m, 2, "task.raster.origin_m")
    _finite_list(raster.size_m, 2, "task.raster.size_m")
    _require(raster.direction in ("x", "y"), "task.raster.direction",
             f"must be 'x' or 'y', got '{raster.direction}'")
    along, across = (0, 1) if raster.direction == "x" else (1, 0)
    _require(raster.size_m[along] > 0, f"task.raster.size_m[{along}]",
             f"the passes' length must be > 0, got {raster.size_m[along]}")
    _non_negative(raster.size_m[across], f"task.raster.size_m[{across}]")
    _positive(raster.step_over_m, "task.raster.step_over_m")
    _require(raster.size_m[across] / raster.step_over_m <= 1000, "task.raster.step_over_m",
             f"{raster.step_over_m} m makes more than 1000 passes over "
             f"{raster.size_m[across]} m")
    for i, p in enumerate(RasterWaypoints(raster)):
        _require(bool(np.all(np.abs(p) + radius <= half)), "task.raster",
                 f"corner {i} of the raster, ({p[0]:.4g}, {p[1]:.4g}), puts the disc off the "
                 f"wall face (half size {half.tolist()} m)")


def _validate_removal(s: Scenario) -> None:
    """Checks the removal map's grid and update period against the plant and the path speed."""
    m = s.removal
    _positive(s.wall.specific_grinding_energy_J_per_mm3, "wall.specific_grinding_energy_J_per_mm3")
    _positive(m.cell_size_m, "removal.cell_size_m")
    _non_negative(m.margin_m, "removal.margin_m")
    if m.update_period_s is not None:
        _positive(m.update_period_s, "removal.update_period_s")
        steps = m.update_period_s / s.plant.time_step
        _require(abs(steps - round(steps)) < 1e-6 and round(steps) >= 1,
                 "removal.update_period_s", f"must be a multiple of plant.time_step "
                 f"({s.plant.time_step} s), got {m.update_period_s}")
        travel = s.task.v_max_m_per_s * m.update_period_s
        _require(travel <= 0.5 * m.cell_size_m * (1 + 1e-9), "removal.update_period_s",
                 f"the disc travels {travel * 1000:.3g} mm per update at task.v_max_m_per_s, "
                 f"more than half a cell (removal.cell_size_m {m.cell_size_m * 1000:g} mm); "
                 "update more often, use larger cells, or omit it to derive it")
    if m.enabled:
        waypoints = np.asarray(PathWaypoints(s.task), float)
        extent = np.ptp(waypoints, axis=0) + s.tool.disc_diameter_m + 2 * m.margin_m
        cells = float(np.prod(np.ceil(extent / m.cell_size_m) + 1))
        _require(cells <= 4e6, "removal.cell_size_m",
                 f"{m.cell_size_m} m cells make a map of {cells:.3g} cells over the path "
                 "(at most 4 million)")


def _validate_baselines(s: Scenario) -> None:
    """Checks the baseline controllers' gains (the section is used only by them)."""
    b = s.baselines
    for name in ("impedance_stiffness_N_per_m", "admittance_mass_kg",
                 "position_stiffness_Nm_per_rad"):
        _positive(getattr(b, name), f"baselines.{name}")
    for name in ("impedance_damping_Ns_per_m", "admittance_damping_Ns_per_m",
                 "position_damping", "ik_damping_m"):
        _non_negative(getattr(b, name), f"baselines.{name}")
    dt = 1.0 / s.control.rate_hz
    _require(
        b.admittance_damping_Ns_per_m * dt / b.admittance_mass_kg < 2.0,
        "baselines.admittance_mass_kg",
        f"{b.admittance_mass_kg} kg is too light for the damping at the control rate "
        f"(needs > admittance_damping_Ns_per_m / (2 control.rate_hz) = "
        f"{b.admittance_damping_Ns_per_m * dt / 2:.3g} kg)",
    )

def _JointMargin(margin_deg: float, field_name: str) -> None:
    """A joint-limit margin [deg]: >= 0, and leaving every joint of the LWR 4+ a range."""
    _non_negative(margin_deg, field_name)
    j = min(range(7), key=lambda i: lwr4plus.POSITION_LIMITS_DEG[i])
    limit = lwr4plus.POSITION_LIMITS_DEG[j]
    _require(margin_deg < limit, field_name,
             f"{margin_deg:g} deg leaves joint {j + 1} ({lwr4plus.JOINT_NAMES[j]}, +-{limit:g} "
             "deg) no range")


def _validate_safety(s: Scenario) -> None:
    """Checks the safety supervisor's limits."""
    f = s.safety
    _require(math.isfinite(f.max_force_ratio) and f.max_force_ratio > 1.0,
             "safety.max_force_ratio",
             f"must be > 1 (F_max above F_final), got {f.max_force_ratio}")
    _require(math.isfinite(f.contact_loss_ratio) and 0.0 < f.contact_loss_ratio < 1.0,
             "safety.contact_loss_ratio", f"must be in (0, 1), got {f.contact_loss_ratio}")
    for name in ("retract_distance_m", "contact_loss_time_s", "max_penetration_m"):
        _positive(getattr(f, name), f"safety.{name}")
    for name in ("force_error_ratio", "ft_stale_time_s", "ft_mismatch_N",
                 "ft_mismatch_time_s", "stop_after_s"):
        _non_negative(getattr(f, name), f"safety.{name}")
    _JointMargin(f.joint_limit_margin_deg, "safety.joint_limit_margin_deg")
    for name in ("velocity_limit_fraction", "torque_limit_fraction"):
        value = getattr(f, name)
        _require(math.isfinite(value) and 0.0 < value <= 1.0, f"safety.{name}",
                 f"must be in (0, 1], got {value}")
    period = 1.0 / s.control.rate_hz
    _require(f.contact_loss_time_s >= period, "safety.contact_loss_time_s",
             f"must be at least one control period ({period} s)")


def _validate_hardware(s: Scenario) -> None:
    """Checks the hardware section; the timing only where the LCM interface is used."""
    h = s.hardware
    _require(
        h.interface in ("simulation", "lcm"), "hardware.interface",
        f"must be 'simulation' or 'lcm', got '{h.interface}'",
    )
    _require(bool(h.lcm_url.strip()), "hardware.lcm_url", "must not be empty")
    _require(isinstance(h.allow_network_lcm, bool), "hardware.allow_network_lcm",
             f"must be true or false, got {h.allow_network_lcm!r}")
    problem = LcmUrlProblem(h.lcm_url, h.allow_network_lcm)
    _require(problem is None, "hardware.lcm_url", problem or "")
    channels = ("command_channel", "status_channel", "ft_channel", "camera_channel")
    seen: dict[str, str] = {}
    for name in channels:
        channel = getattr(h, name).strip()
        _require(bool(channel), f"hardware.{name}", "must not be empty")
        _require(channel not in seen, f"hardware.{name}",
                 f"'{channel}' is also hardware.{seen.get(channel)}: each message type needs "
                 "its own channel")
        seen[channel] = name
    _require(1 <= h.fri_port <= 65535, "hardware.fri_port", f"must be 1..65535, got {h.fri_port}")
    for name, interface in (("bridge_host", True), ("krc_address", False)):
        problem = Ipv4Problem(getattr(h, name), interface)
        _require(problem is None, f"hardware.{name}", problem or "")
    _require(
        not ipaddress.IPv4Address(h.bridge_host.strip()).is_loopback
        or ipaddress.IPv4Address(h.krc_address.strip()).is_loopback,
        "hardware.krc_address",
        f"{h.krc_address} cannot reach a bridge listening on {h.bridge_host} (loopback "
        "only); set hardware.bridge_host to the interface facing the KRC",
    )
    _require(
        math.isfinite(h.fri_cycle_s) and lwr4plus.FRI_CYCLE_RANGE_S[0] - 1e-12 <= h.fri_cycle_s
        <= lwr4plus.FRI_CYCLE_RANGE_S[1] + 1e-12,
        "hardware.fri_cycle_s", f"FRI cycles are 1-100 ms, got {h.fri_cycle_s} s",
    )
    _require(
        h.ft_source in ("krl", "lcm"), "hardware.ft_source",
        f"must be 'krl' or 'lcm', got '{h.ft_source}'",
    )
    _require(
        math.isfinite(h.command_wait_fraction) and 0 <= h.command_wait_fraction < 1,
        "hardware.command_wait_fraction", f"must be in [0, 1), got {h.command_wait_fraction}",
    )
    _require(h.max_missed_cycles >= 1, "hardware.max_missed_cycles", "must be >= 1")
    _require(math.isfinite(h.max_status_gap_s) and h.fri_cycle_s <= h.max_status_gap_s <= 1.0,
             "hardware.max_status_gap_s",
             f"must be between one FRI cycle ({h.fri_cycle_s} s) and 1 s, got "
             f"{h.max_status_gap_s}")
    _require(h.max_missed_cycles * h.fri_cycle_s <= 1.0, "hardware.max_missed_cycles",
             f"{h.max_missed_cycles} cycles of {h.fri_cycle_s} s is more than 1 s without "
             "fresh data before the bridge holds")
    _positive(h.max_contact_force_N, "hardware.max_contact_force_N")
    _JointMargin(h.joint_limit_margin_deg, "hardware.joint_limit_margin_deg")
    for name in ("max_additive_torque_Nm", "hold_stiffness_Nm_per_rad"):
        values = getattr(h, name)
        _finite_list(values, 7, f"hardware.{name}")
        for i, v in enumerate(values):
            _positive(v, f"hardware.{name}[{i}]")
    for i, (v, limit) in enumerate(zip(h.max_additive_torque_Nm, lwr4plus.TORQUE_LIMITS_NM,
                                       strict=True)):
        _require(v <= limit, f"hardware.max_additive_torque_Nm[{i}]",
                 f"{v:g} N.m is above the LWR 4+'s torque limit of joint {i + 1} "
                 f"({lwr4plus.JOINT_NAMES[i]}: {limit:g} N.m)")
    _non_negative(h.hold_damping, "hardware.hold_damping")
    if h.interface != "lcm":
        return
    # The controller is clocked by the status messages: each control tick
    # must fall on an FRI cycle, and the simulated KRC steps its plant in
    # whole time steps.
    control_period = 1.0 / s.control.rate_hz
    ratio = control_period / h.fri_cycle_s
    _require(
        abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1, "hardware.fri_cycle_s",
        f"the control period {control_period} s must be a multiple of it ({h.fri_cycle_s} s)",
    )
    _require(
        h.max_missed_cycles >= round(ratio), "hardware.max_missed_cycles",
        f"must be >= {round(ratio)}, the FRI cycles per control period",
    )
    steps = h.fri_cycle_s / s.plant.time_step
    _require(
        abs(steps - round(steps)) < 1e-6, "hardware.fri_cycle_s",
        f"must be a multiple of plant.time_step ({s.plant.time_step} s)",
    )
