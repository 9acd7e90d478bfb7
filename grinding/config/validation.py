"""Validation of a scenario: every value that can be checked without a plant.

Each field's own type, bounds and choices are declared once, with the field
(:func:`grinding.config.fields.Field` in :mod:`grinding.config.scenario`), and
checked by :func:`grinding.config.fields.CheckFields`; the rules here tie
fields together. Each check names the offending field and value in a
one-line :class:`ScenarioError`.
"""

from __future__ import annotations

import ipaddress
import math
import urllib.parse

import numpy as np

from grinding.config import lwr4plus
from grinding.config.fields import CheckFields, OneLine, Require, ScenarioError  # noqa: F401
from grinding.config.scenario import (
    ContactThreshold,
    FilteredSensorNoise,
    PathWaypoints,
    RasterWaypoints,
    Scenario,
    TouchForce,
)


def _Positive(value: float, field_name: str) -> None:
    Require(
        math.isfinite(value) and value > 0, field_name, f"must be > 0, got {value}"
    )


def _FiniteList(values, n: int | None, field_name: str) -> None:
    ok = all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)
    Require(ok, field_name, f"must hold finite numbers, got {values}")
    if n is not None:
        Require(len(values) == n, field_name, f"must hold {n} numbers, got {len(values)}")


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

    First each field against its own declaration (type, bounds, choices,
    length: :func:`~grinding.config.fields.CheckFields`), then the rules that
    tie fields together.

    Raises:
        ScenarioError: For the first invalid value, naming its field.
    """
    CheckFields(s)
    _ValidateRobot(s)
    _ValidateToolAndWall(s)
    _ValidateCamera(s)
    _ValidateTask(s)
    _ValidateTransition(s)
    _ValidatePlant(s)
    _ValidateRemoval(s)
    _ValidateBaselines(s)
    _ValidateHardware(s)
    _ValidateSafety(s)


def _ValidateRobot(s: Scenario) -> None:
    """The start pose against the locked joint; the weld lock against the solver."""
    if s.robot.initial_q_deg is not None:
        lock = s.robot.locked_joint - 1
        Require(abs(s.robot.initial_q_deg[lock] - s.robot.locked_joint_angle_deg) < 1e-6,
                 f"robot.initial_q_deg[{lock}]",
                 f"the locked joint E1 starts at {s.robot.initial_q_deg[lock]} deg, but "
                 f"robot.locked_joint_angle_deg holds it at {s.robot.locked_joint_angle_deg} deg")
    Require(
        s.robot.lock_mode != "weld" or s.plant.discrete_contact_approximation == "sap",
        "robot.lock_mode",
        "'weld' locks the joint in the plant, which needs "
        "plant.discrete_contact_approximation: sap",
    )


def _ValidateToolAndWall(s: Scenario) -> None:
    """The disc inside the tool, the pair of hydroelastic contacts, the real wall, the marker."""
    t, w = s.tool, s.wall
    Require(
        t.disc_thickness_m < t.tool_length_m, "tool.disc_thickness_m",
        "must be shorter than tool.tool_length_m",
    )
    Require(
        t.disc_hydroelastic == "compliant" or w.hydroelastic == "compliant",
        "wall.hydroelastic", "a rigid disc needs a compliant wall (Drake has no rigid-rigid "
        "hydroelastic contact)",
    )
    Require(
        t.disc_hydroelastic == "rigid" or w.hydroelastic == "rigid",
        "wall.hydroelastic", "a compliant disc needs a rigid wall (the wall collides as a "
        "half-space, and Drake has no compliant hydroelastic contact with a compliant half-space)",
    )
    dev = s.wall_deviation
    Require(abs(w.yaw_deg + dev.yaw_deg) < 45, "wall_deviation.yaw_deg",
             f"the real wall's yaw ({w.yaw_deg + dev.yaw_deg} deg) must be within +-45 deg")
    Require(abs(w.pitch_deg + dev.pitch_deg) < 45, "wall_deviation.pitch_deg",
             f"the real wall's pitch ({w.pitch_deg + dev.pitch_deg} deg) must be within +-45 deg")
    m = w.marker
    half = np.array(w.size_m[:2]) / 2
    Require(
        bool(np.all(np.abs(m.position_m) + m.side_m / 2 <= half)), "wall.marker.position_m",
        "the marker must lie on the wall face",
    )


def _ValidateCamera(s: Scenario) -> None:
    """The camera's measurement age against its frame period."""
    c = s.camera
    Require(c.max_measurement_age_s >= 1.0 / c.rate_hz, "camera.max_measurement_age_s",
             f"must be at least one frame period (1 / camera.rate_hz = {1.0 / c.rate_hz} s)")


def _ValidateTask(s: Scenario) -> None:
    """The force targets, the path on the wall face and the start distance."""
    k = s.task
    Require(
        k.initial_force_N <= k.force_N, "task.initial_force_N",
        f"must be in [0, task.force_N], got {k.initial_force_N}",
    )
    r = s.tool.disc_diameter_m / 2
    half = np.array(s.wall.size_m[:2]) / 2
    Require((k.waypoints_m is None) != (k.raster is None), "task.raster" if k.raster is not None
             else "task.waypoints_m", "give exactly one of task.waypoints_m and task.raster "
             "(a scenario deriving from one with waypoints sets task.waypoints_m: null)")
    if k.raster is None:
        Require(len(k.waypoints_m) >= 1, "task.waypoints_m", "needs at least one waypoint")
        for i, p in enumerate(k.waypoints_m):
            _FiniteList(p, 2, f"task.waypoints_m[{i}]")
            Require(
                bool(np.all(np.abs(p) + r <= half)), f"task.waypoints_m[{i}]",
                f"{p} puts the disc off the wall face (half size {half.tolist()} m)",
            )
    else:
        _ValidateRaster(k.raster, r, half)
    Require(k.start_distance_m > s.transition.D_final_m,
             "task.start_distance_m",
             f"must be beyond transition.D_final_m ({s.transition.D_final_m} m), "
             f"got {k.start_distance_m}")


def _ValidateTransition(s: Scenario) -> None:
    """The transition range, the contact threshold against the noise, the approach schedule."""
    tr = s.transition
    Require(
        tr.D_final_m < tr.D_initial_m, "transition.D_final_m",
        f"must be < transition.D_initial_m ({tr.D_final_m} >= {tr.D_initial_m})",
    )
    if tr.contact_force_N is not None:
        white, vibration = FilteredSensorNoise(s)
        Require(
            tr.contact_force_N > 5 * white + vibration, "transition.contact_force_N",
            f"{tr.contact_force_N} N must exceed 5 x the filtered force's noise plus its "
            f"vibration ({5 * white:.3f} + {vibration:.3f} N, from ft_sensor and "
            "gains.filter_samples), or the sensor alone latches t_impact; omit it to derive it",
        )
    if tr.approach_schedule:
        _ValidateApproachSchedule(s)


def _ValidateApproachSchedule(s: Scenario) -> None:
    """What the approach schedule's creep needs: its distance, the gains, a felt touch force."""
    tr, k = s.transition, s.task
    Require(tr.creep_distance_m >= tr.D_final_m,
             "transition.creep_distance_m",
             f"must be >= transition.D_final_m ({tr.D_final_m} m), got {tr.creep_distance_m}")
    for ok, field_name, what in (
            (s.gains.force_ramp_start == "contact", "gains.force_ramp_start",
             "'contact' (a ramp from S_f reaching 1 would push the creeping disc)"),
            (s.gains.approach_damping, "gains.approach_damping",
             "true (the damping holds the creep speed)"),
            (s.gains.force_damping_Ns_per_m > 0, "gains.force_damping_Ns_per_m",
             "> 0 (the damping holds the creep speed)")):
        Require(ok, field_name, f"transition.approach_schedule needs {field_name} {what}")
    touch, D_f = TouchForce(s), s.gains.force_damping_Ns_per_m
    Require(touch < k.force_N, "transition.contact_speed_m_per_s",
             f"the touch force D_f x {tr.contact_speed_m_per_s} m/s = {touch:g} N must be "
             f"below task.force_N ({k.force_N:g} N): at most "
             f"{k.force_N / max(D_f, 1e-12):.2g} m/s")
    felt = 1.25 * ContactThreshold(s)
    Require(touch >= felt, "transition.contact_speed_m_per_s",
             f"the touch force D_f x {tr.contact_speed_m_per_s} m/s = {touch:g} N must be "
             f"at least 1.25 x the contact threshold ({felt:.3g} N), or the creeping disc "
             f"is never felt on the wall: at least {felt / max(D_f, 1e-12):.2g} m/s")


def _ValidatePlant(s: Scenario) -> None:
    """Drake's plant config (no declaration of ours): its step against the control period."""
    _Positive(s.plant.time_step, "plant.time_step")
    Require(
        s.plant.discrete_contact_approximation in ("sap", "lagged", "similar", "tamsi"),
        "plant.discrete_contact_approximation",
        f"unknown solver '{s.plant.discrete_contact_approximation}'",
    )
    control_period = 1.0 / s.control.rate_hz
    ratio = control_period / s.plant.time_step
    Require(
        abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1, "plant.time_step",
        f"the control period {control_period} s must be a multiple of it",
    )


def _ValidateRaster(raster, radius: float, half: np.ndarray) -> None:
    """Checks ``task.raster``: its extents, its passes, every corner with the disc on the face."""
    along, across = (0, 1) if raster.direction == "x" else (1, 0)  # each extent >= 0: declared
    Require(raster.size_m[along] > 0, f"task.raster.size_m[{along}]",
             f"the passes' length must be > 0, got {raster.size_m[along]}")
    Require(raster.size_m[across] / raster.step_over_m <= 1000, "task.raster.step_over_m",
             f"{raster.step_over_m} m makes more than 1000 passes over "
             f"{raster.size_m[across]} m")
    for i, p in enumerate(RasterWaypoints(raster)):
        Require(bool(np.all(np.abs(p) + radius <= half)), "task.raster",
                 f"corner {i} of the raster, ({p[0]:.4g}, {p[1]:.4g}), puts the disc off the "
                 f"wall face (half size {half.tolist()} m)")


def _ValidateRemoval(s: Scenario) -> None:
    """Checks the removal map's grid and update period against the plant and the path speed."""
    m = s.removal
    if m.update_period_s is not None:
        steps = m.update_period_s / s.plant.time_step
        Require(abs(steps - round(steps)) < 1e-6 and round(steps) >= 1,
                 "removal.update_period_s", f"must be a multiple of plant.time_step "
                 f"({s.plant.time_step} s), got {m.update_period_s}")
        travel = s.task.v_max_m_per_s * m.update_period_s
        Require(travel <= 0.5 * m.cell_size_m * (1 + 1e-9), "removal.update_period_s",
                 f"the disc travels {travel * 1000:.3g} mm per update at task.v_max_m_per_s, "
                 f"more than half a cell (removal.cell_size_m {m.cell_size_m * 1000:g} mm); "
                 "update more often, use larger cells, or omit it to derive it")
    if m.enabled:
        waypoints = np.asarray(PathWaypoints(s.task), float)
        extent = np.ptp(waypoints, axis=0) + s.tool.disc_diameter_m + 2 * m.margin_m
        cells = float(np.prod(np.ceil(extent / m.cell_size_m) + 1))
        Require(cells <= 4e6, "removal.cell_size_m",
                 f"{m.cell_size_m} m cells make a map of {cells:.3g} cells over the path "
                 "(at most 4 million)")


def _ValidateBaselines(s: Scenario) -> None:
    """Checks the admittance baseline's mass against its damping at the control rate."""
    b = s.baselines
    dt = 1.0 / s.control.rate_hz
    Require(
        b.admittance_damping_Ns_per_m * dt / b.admittance_mass_kg < 2.0,
        "baselines.admittance_mass_kg",
        f"{b.admittance_mass_kg} kg is too light for the damping at the control rate "
        f"(needs > admittance_damping_Ns_per_m / (2 control.rate_hz) = "
        f"{b.admittance_damping_Ns_per_m * dt / 2:.3g} kg)",
    )


def _JointMargin(margin_deg: float, field_name: str) -> None:
    """A joint-limit margin [deg] (>= 0, declared) leaving every joint of the LWR 4+ a range."""
    j = min(range(7), key=lambda i: lwr4plus.POSITION_LIMITS_DEG[i])
    limit = lwr4plus.POSITION_LIMITS_DEG[j]
    Require(margin_deg < limit, field_name,
             f"{margin_deg:g} deg leaves joint {j + 1} ({lwr4plus.JOINT_NAMES[j]}, +-{limit:g} "
             "deg) no range")


def _ValidateSafety(s: Scenario) -> None:
    """Checks the safety supervisor's joint margin and contact-loss time."""
    f = s.safety
    _JointMargin(f.joint_limit_margin_deg, "safety.joint_limit_margin_deg")
    period = 1.0 / s.control.rate_hz
    Require(f.contact_loss_time_s >= period, "safety.contact_loss_time_s",
             f"must be at least one control period ({period} s)")


def _ValidateHardware(s: Scenario) -> None:
    """Checks the hardware section; the timing only where the LCM interface is used."""
    h = s.hardware
    Require(bool(h.lcm_url.strip()), "hardware.lcm_url", "must not be empty")
    problem = LcmUrlProblem(h.lcm_url, h.allow_network_lcm)
    Require(problem is None, "hardware.lcm_url", problem or "")
    channels = ("command_channel", "status_channel", "ft_channel", "camera_channel")
    seen: dict[str, str] = {}
    for name in channels:
        channel = getattr(h, name).strip()
        Require(bool(channel), f"hardware.{name}", "must not be empty")
        Require(channel not in seen, f"hardware.{name}",
                 f"'{channel}' is also hardware.{seen.get(channel)}: each message type needs "
                 "its own channel")
        seen[channel] = name
    for name, interface in (("bridge_host", True), ("krc_address", False)):
        problem = Ipv4Problem(getattr(h, name), interface)
        Require(problem is None, f"hardware.{name}", problem or "")
    Require(
        not ipaddress.IPv4Address(h.bridge_host.strip()).is_loopback
        or ipaddress.IPv4Address(h.krc_address.strip()).is_loopback,
        "hardware.krc_address",
        f"{h.krc_address} cannot reach a bridge listening on {h.bridge_host} (loopback "
        "only); set hardware.bridge_host to the interface facing the KRC",
    )
    Require(h.fri_cycle_s <= h.max_status_gap_s,
             "hardware.max_status_gap_s",
             f"must be between one FRI cycle ({h.fri_cycle_s} s) and 1 s, got "
             f"{h.max_status_gap_s}")
    Require(h.max_missed_cycles * h.fri_cycle_s <= 1.0, "hardware.max_missed_cycles",
             f"{h.max_missed_cycles} cycles of {h.fri_cycle_s} s is more than 1 s without "
             "fresh data before the bridge holds")
    _JointMargin(h.joint_limit_margin_deg, "hardware.joint_limit_margin_deg")
    for i, (v, limit) in enumerate(zip(h.max_additive_torque_Nm, lwr4plus.TORQUE_LIMITS_NM,
                                       strict=True)):
        Require(v <= limit, f"hardware.max_additive_torque_Nm[{i}]",
                 f"{v:g} N.m is above the LWR 4+'s torque limit of joint {i + 1} "
                 f"({lwr4plus.JOINT_NAMES[i]}: {limit:g} N.m)")
    if h.interface != "lcm":
        return
    # The controller is clocked by the status messages: each control tick
    # must fall on an FRI cycle, and the simulated KRC steps its plant in
    # whole time steps.
    control_period = 1.0 / s.control.rate_hz
    ratio = control_period / h.fri_cycle_s
    Require(
        abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1, "hardware.fri_cycle_s",
        f"the control period {control_period} s must be a multiple of it ({h.fri_cycle_s} s)",
    )
    Require(
        h.max_missed_cycles >= round(ratio), "hardware.max_missed_cycles",
        f"must be >= {round(ratio)}, the FRI cycles per control period",
    )
    steps = h.fri_cycle_s / s.plant.time_step
    Require(
        abs(steps - round(steps)) < 1e-6, "hardware.fri_cycle_s",
        f"must be a multiple of plant.time_step ({s.plant.time_step} s)",
    )
