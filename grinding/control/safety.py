"""The safety supervisor: the last block of the controller, checked every control tick.

A grinding arm presses 80 N on a wall with a disc at 11000 rpm; one wrong
command can break the wall, the tool or the arm. :class:`SafetySupervisor`
sits between the controller's laws and the KUKA interface: the raw commands
and the measurements go in, the commands the arm receives come out on the
same port names (joint_position_command, joint_torque_command,
joint_stiffness, joint_damping), so the station, simulated or real, cannot
tell it is there. It also samples and holds those commands at the control
rate (it replaces the zero-order holds the controller had), so in ``run`` it
passes them through unchanged, on the same ticks.

Modes (:class:`Mode`, by severity) and what trips them (one row of :data:`FAULTS`
each, its :class:`Reason`; the table's order is the check order):

- ``run``: pass-through.
- ``stop_approach`` (recoverable): the wall distance is invalid before
  contact (the camera's ``stop_approach``, or a non-finite D_wall without a
  camera): the path is held until it is valid again.
- ``reapproach`` (recoverable): contact lost while grinding (the raw normal
  force below ``contact_loss_ratio`` x F_final for ``contact_loss_time_s``,
  from t_impact + w on): the path is held, the transition's latch is reset
  (once the force filter has forgotten the old contact) so that S_f follows
  D_wall again and F_d restarts its ramp at the next latch; the path resumes
  once the contact is felt again, the ramp is over and the force is above the
  contact-loss level. A disc that gets more than ``max_penetration_m`` beyond
  the wall face without a contact force (a hole) holds (``no_wall``).
- ``retract`` (latched): the raw normal force above F_max on 2 of the last 3
  ticks (``overforce``; a single-sample outlier never trips), or above F_d +
  ``force_error_ratio`` x F_final while grinding (``force_error``: a force
  loop going unstable, a bump; both bands at least the raw force's noise
  band, ``grinding.config.RawForceNoiseBand``, so the sensor's noise alone
  never trips them), a frozen F/T reading in contact
  (``ft_stale``), or the measured force far from the commanded one for a
  while in contact (``ft_mismatch``: a drifting bias): the
  force command goes to zero (no additive torque) and the positioning joints
  are held stiff at a setpoint ``retract_distance_m`` back along the wall
  normal (J^-1 of the wrist centre's Jacobian at the trip).
- ``hold`` (latched): a NaN or inf in any input or raw command
  (``non_finite``), a joint at its position, velocity or torque limit
  (``joint_position``, ``joint_velocity``, ``joint_torque``), ``no_wall``: the
  last valid measured position, zero additive torque, the FRI bridge's hold
  impedance (``hardware.hold_stiffness_Nm_per_rad``, ``hardware.hold_damping``).

Latency: the check runs on the tick's inputs, in the same discrete update that
samples the commands, so the safe commands are the ones sent from that tick
on: the arm gets them at the same time it would have got the raw ones (zero
control periods after the tick where the fault is detectable; for the
overforce, whose median needs two samples above F_max, one period after the
force first exceeds it).

On the LCM interface the bridge takes the joint impedance from its own
configuration (``grinding.diagrams.lcm_station.ImpedanceCheck``), so there the hold
keeps the commanded impedance and holds with additive torques: the same
joint spring and damper, K_hold - k on each joint (:func:`HoldTorque`); the
bridge's own safe hold covers invalid measurements.

Each equation is a plain function (:func:`SupervisorStep`,
:func:`SafeCommands`, :func:`RetractSetpoint`, :func:`HoldTorque`); the
systems call them.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem

from grinding.config import ContactThreshold, RawForceNoiseBand, Scenario
from grinding.control.finite_guard import AllFinite
from grinding.control.joint_safety import HoldImpedance, SoftJointLimits
from grinding.control.opspace import POSITIONING_JOINTS
from grinding.framework.callback_times import Timed
from grinding.framework.layout import BOOL, Layout
from grinding.framework.selectors import AddJoin
from grinding.model.arm_model import ArmModel, DeclarePlantContext
from grinding.model.cell_model import WallFacePose


class Mode(enum.IntEnum):
    """The supervisor's modes, by increasing severity."""

    RUN = 0
    STOP_APPROACH = 1
    REAPPROACH = 2
    RETRACT = 3
    HOLD = 4


LATCHED = (Mode.RETRACT, Mode.HOLD)  # left only by a new run
MODE_NAMES = {m: m.name.lower() for m in Mode}


@dataclass
class SafetyLimits:
    """What the supervisor checks against, in SI units (vectors over joints 1..7)."""

    F_max_N: float  # [N]
    F_final_N: float  # the target force [N]
    force_error_N: float  # the band above F_d while grinding [N]
    F_contact_loss_N: float  # [N]
    contact_loss_time_s: float  # [s]
    ramp_time_s: float  # w of Eq. 13 [s]
    contact_force_N: float  # the transition's contact threshold [N]
    max_penetration_m: float  # [m]
    q_lower_rad: np.ndarray  # [rad], the margin included
    q_upper_rad: np.ndarray
    v_max_rad_per_s: np.ndarray  # [rad/s], the fraction included
    tau_max_Nm: np.ndarray  # [N.m], the fraction included
    ft_stale_time_s: float = 0.0  # [s], 0: off
    ft_mismatch_N: float = 0.0  # [N], 0: off
    ft_mismatch_time_s: float = 0.0  # [s]
    filter_window_s: float = 0.2  # the force filter's window [s]
    act: bool = True  # false: only record
    reapproach: bool = True  # false: contact loss holds

    def __post_init__(self):
        # The per-tick checks run on Python floats.
        self.q_lower_rad_list = np.asarray(self.q_lower_rad, float).tolist()
        self.q_upper_rad_list = np.asarray(self.q_upper_rad, float).tolist()
        self.v_max_rad_per_s_list = np.asarray(self.v_max_rad_per_s, float).tolist()
        self.tau_max_Nm_list = np.asarray(self.tau_max_Nm, float).tolist()

    @classmethod
    def FromScenario(cls, scenario: Scenario, reapproach: bool = True,
                     model: ArmModel | None = None) -> SafetyLimits:
        """The limits of ``scenario.safety`` and the arm model's joint limits.

        Args:
            scenario: The scenario.
            reapproach: Contact loss re-approaches (false: holds).
            model: The controller's arm model (default: one built here).
        """
        f = scenario.safety
        limits = (model if model is not None else ArmModel(scenario)).limits
        q_lower, q_upper = SoftJointLimits(limits, f.joint_limit_margin_deg)
        F, noise = scenario.task.force_N, RawForceNoiseBand(scenario)
        return cls(
            F_max_N=max(f.max_force_ratio * F, F + noise), F_final_N=F,
            force_error_N=max(f.force_error_ratio * F, noise) if f.force_error_ratio > 0 else 0.0,
            F_contact_loss_N=f.contact_loss_ratio * scenario.task.force_N,
            contact_loss_time_s=f.contact_loss_time_s, ramp_time_s=scenario.task.ramp_time_s,
            contact_force_N=ContactThreshold(scenario),
            max_penetration_m=f.max_penetration_m, q_lower_rad=q_lower, q_upper_rad=q_upper,
            v_max_rad_per_s=f.velocity_limit_fraction * limits["velocity"],
            tau_max_Nm=f.torque_limit_fraction * limits["effort"],
            ft_stale_time_s=f.ft_stale_time_s, ft_mismatch_N=f.ft_mismatch_N,
            ft_mismatch_time_s=f.ft_mismatch_time_s,
            filter_window_s=scenario.gains.filter_samples / scenario.ft_sensor.rate_hz,
            act=f.enabled, reapproach=reapproach)


class SupervisorInputs(NamedTuple):
    """One tick's inputs (raw measurements, controller signals, raw commands).

    The vectors may be numpy arrays or lists; the supervisor's own update
    passes Python lists (numpy's per-call overhead dominates at this size).
    ``u._replace(...)`` gives a modified copy.
    """

    t: float
    q: Sequence[float]
    v: Sequence[float]
    wrench: Sequence[float]  # [tx ty tz fx fy fz] in S
    F_normal: float  # raw normal force [N], + pressing
    F_filtered: float
    F_cmd: float
    F_d: float  # the force reference (Eq. 13) [N]
    D_wall: float
    t_impact: float  # +inf before the latch
    t_contact: float
    approach_stop: bool | None  # the camera's stop_approach; None: no camera
    q_cmd: Sequence[float]
    tau_cmd: Sequence[float]
    k_cmd: Sequence[float]
    d_cmd: Sequence[float]


# The supervisor's memory: one plain vector of discrete state. safety_status
# is its first fields (STATUS).
STATE = Layout((
    ("mode", 1), ("reason", 1), ("trip_time", 1),  # of the current (or last) trip
    ("trips", 1), ("first_reason", 1), ("first_trip_time", 1),
    ("low_since", 1),  # the force below the contact-loss level since [s]
    ("same_since", 1),  # the F/T reading (ft_last) first seen at [s]
    ("mismatch_since", 1),
    ("F_hist", 3),  # the raw normal force of the last 3 ticks
    ("ft_last", 6), ("q_valid", 7), ("v_valid", 7),
    ("q_target", 7),  # the hold's or the retract's setpoint
    ("hold_path", 1, BOOL), ("reset", 1, BOOL),
    ("flushed", 1, BOOL),  # the force filter has dropped below contact since the trip
))
# safety_status: [mode, reason, trip_time, trips, first_reason, first_trip_time].
STATUS = STATE.Take("mode", "reason", "trip_time", "trips", "first_reason", "first_trip_time")
STATUS_SIZE = STATUS.size
S = STATE.indices
assert STATE.fields[:len(STATUS)] == STATUS.fields  # the status is the state's beginning


def InitialState(q0: Sequence[float]) -> list[float]:
    """The state before any tick: running, no trip, the last valid pose ``q0`` (at rest)."""
    x = STATE.Zeros()
    x[S.mode], x[S.reason] = float(Mode.RUN), 0.0
    x[S.trip_time] = x[S.first_trip_time] = math.nan
    x[S.first_reason] = 0.0
    x[S.low_since] = x[S.same_since] = x[S.mismatch_since] = math.inf
    x[S.F_hist] = [math.nan] * 3
    x[S.ft_last] = [math.nan] * 6
    x[S.q_valid] = list(map(float, q0))
    x[S.q_target] = list(map(float, q0))
    return x


def StateFields(x: Sequence[float]) -> dict:
    """The state's fields by name (floats, bools, lists for the vectors): for reading, not
    per tick."""
    return STATE.Read(x)


def WithFields(x: Sequence[float], **fields) -> list[float]:
    """A copy of the state with some fields replaced (for tests and tools, not per tick)."""
    return STATE.With(x, **fields)


def _IsOutside(x: Sequence[float], lower: Sequence[float], upper: Sequence[float]) -> bool:
    """Whether an element of x is below its lower or above its upper bound."""
    return any(v < lo or v > hi for v, lo, hi in zip(x, lower, upper, strict=True))


def Median3(values: Sequence[float]) -> float:
    """The median of the last three samples: one outlier cannot move it past the other two.

    NaN entries (no sample yet) are left out; with fewer than two samples it is NaN.
    """
    finite = sorted(v for v in values if math.isfinite(v))
    if len(finite) < 2:
        return math.nan
    return finite[1] if len(finite) == 3 else 0.5 * (finite[0] + finite[1])


def IsGrinding(u: SupervisorInputs, lim: SafetyLimits) -> bool:
    """Whether the disc is grinding: latched, and the force ramp (w) is over."""
    return math.isfinite(u.t_impact) and u.t >= u.t_impact + lim.ramp_time_s


def IsDistanceInvalid(u: SupervisorInputs) -> bool:
    """Before contact, the camera stops the approach (or, without one, D_wall is not finite)."""
    if math.isfinite(u.t_impact):
        return False
    if u.approach_stop is not None:
        return bool(u.approach_stop)
    return not math.isfinite(u.D_wall)


# ---------------------------------------------------------------------------
# The faults: one table row each.
#
# A check is a predicate of (x, u, lim, commands): x the state after this
# tick's bookkeeping (force history, staleness and mismatch timers; see
# SupervisorStep), u the tick's inputs, lim the limits, commands whether the
# raw commands are sent in the current mode (false in a latched mode, where
# only the measurements are checked).


def _NonFinite(x, u, lim, commands) -> bool:
    raw = (u.q_cmd, u.tau_cmd, u.k_cmd, u.d_cmd) if commands else ()
    return not AllFinite(u.q, u.v, u.wrench, *raw)


def _JointPosition(x, u, lim, commands) -> bool:
    return _IsOutside(u.q, lim.q_lower_rad_list, lim.q_upper_rad_list)


def _JointVelocity(x, u, lim, commands) -> bool:
    return any(abs(v) > limit for v, limit in zip(u.v, lim.v_max_rad_per_s_list, strict=True))


def _JointTorque(x, u, lim, commands) -> bool:
    return commands and any(abs(tau) >= limit
                            for tau, limit in zip(u.tau_cmd, lim.tau_max_Nm_list, strict=True))


def _Overforce(x, u, lim, commands) -> bool:
    return Median3(x[S.F_hist]) > lim.F_max_N


def _ForceError(x, u, lim, commands) -> bool:
    return (lim.force_error_N > 0 and IsGrinding(u, lim) and math.isfinite(u.F_d)
            and Median3(x[S.F_hist]) > u.F_d + lim.force_error_N)


def _FtStale(x, u, lim, commands) -> bool:
    at_wall = math.isfinite(u.t_impact) or math.isfinite(u.t_contact)
    return (lim.ft_stale_time_s > 0 and at_wall
            and u.t - x[S.same_since] >= lim.ft_stale_time_s - 1e-9)


def _FtMismatch(x, u, lim, commands) -> bool:
    return lim.ft_mismatch_N > 0 and u.t - x[S.mismatch_since] >= lim.ft_mismatch_time_s - 1e-9


def _ContactLost(x, u, lim, commands) -> bool:
    return IsGrinding(u, lim) and u.t - x[S.low_since] >= lim.contact_loss_time_s - 1e-9


def _DistanceInvalid(x, u, lim, commands) -> bool:
    return IsDistanceInvalid(u)


def _NoWall(x, u, lim, commands) -> bool:
    # Deep beyond the face with no real contact force (t_contact alone cannot
    # tell: the F/T also feels the arm's push on the tool).
    return (math.isfinite(u.D_wall) and u.D_wall < -lim.max_penetration_m
            and not Median3(x[S.F_hist]) >= lim.F_contact_loss_N)


ALWAYS = tuple(Mode)  # a hard fault: checked in every mode


class Fault(NamedTuple):
    """One row of the supervisor's fault table (:data:`FAULTS`).

    Attributes:
        name: The reason's name (logs, metrics.json).
        code: Its code in ``safety_status`` (stable: logs keep it).
        mode: The mode it trips (with ``SafetyLimits.reapproach`` false, a
            fault that would re-approach holds).
        checked_in: The modes it is checked in (``ALWAYS``: a hard fault).
        check: The predicate (x, u, lim, commands) -> bool.
    """

    name: str
    code: int
    mode: Mode
    checked_in: tuple[Mode, ...]
    check: Callable[[list, SupervisorInputs, SafetyLimits, bool], bool]


# The faults in the order they are checked; on each tick the first that
# trips and leads to a more severe mode than the current one wins. A new
# fault is one row here.
FAULTS: tuple[Fault, ...] = (
    # Non-finite inputs, or raw commands while they are sent.
    Fault("non_finite", 1, Mode.HOLD, ALWAYS, _NonFinite),
    # A measured joint beyond its soft limit (the margin inside the model's).
    Fault("joint_position", 2, Mode.HOLD, ALWAYS, _JointPosition),
    # A measured speed above the velocity limits' fraction.
    Fault("joint_velocity", 3, Mode.HOLD, ALWAYS, _JointVelocity),
    # A commanded additive torque at the torque limits' fraction.
    Fault("joint_torque", 4, Mode.HOLD, ALWAYS, _JointTorque),
    # The median of the last 3 raw normal forces above F_max.
    Fault("overforce", 5, Mode.RETRACT, ALWAYS, _Overforce),
    # The same median above F_d + the force-error band while grinding.
    Fault("force_error", 11, Mode.RETRACT, ALWAYS, _ForceError),
    # A frozen F/T reading at the wall.
    Fault("ft_stale", 6, Mode.RETRACT, ALWAYS, _FtStale),
    # The measured force off the commanded one for a while in contact.
    Fault("ft_mismatch", 7, Mode.RETRACT, ALWAYS, _FtMismatch),
    # The force below the contact-loss level for its time while grinding.
    Fault("contact_lost", 8, Mode.REAPPROACH, (Mode.RUN,), _ContactLost),
    # Before contact, the distance to the wall invalid.
    Fault("distance_invalid", 9, Mode.STOP_APPROACH, (Mode.RUN,), _DistanceInvalid),
    # Re-approaching, the disc deep beyond the face with no contact force: no wall.
    Fault("no_wall", 10, Mode.HOLD, (Mode.REAPPROACH,), _NoWall),
)
assert len({f.code for f in FAULTS}) == len(FAULTS) and all(f.code > 0 for f in FAULTS)

# Why the supervisor tripped (NONE while running): generated from the table.
Reason = enum.IntEnum("Reason", [("NONE", 0)] + [(f.name.upper(), f.code) for f in FAULTS],
                      module=__name__)
Reason.__doc__ = "Why the supervisor tripped (NONE while running): one per row of FAULTS."
REASON_NAMES = {r: r.name.lower() for r in Reason}
REASON_MODE = {Reason(f.code): f.mode for f in FAULTS}  # the mode each reason leads to


def ReasonName(code: float, faults: Sequence[Fault] = FAULTS) -> str | None:
    """The name of a reason code (None for NONE or an unknown code)."""
    try:
        c = int(round(code))
    except (ValueError, OverflowError, TypeError):
        return None
    return next((f.name for f in faults if f.code == c), None)


def TripMode(fault: Fault, lim: SafetyLimits) -> Mode:
    """The mode ``fault`` trips (a re-approach holds when ``lim.reapproach`` is false)."""
    return Mode.HOLD if fault.mode == Mode.REAPPROACH and not lim.reapproach else fault.mode


def FirstFault(x: list[float], u: SupervisorInputs, lim: SafetyLimits, mode: Mode,
               faults: Sequence[Fault] = FAULTS) -> Fault | None:
    """The first fault of ``faults`` checked in ``mode`` that trips a more severe mode.

    ``x`` is the state after this tick's bookkeeping (see :func:`SupervisorStep`).
    In a latched mode (retract, hold), where the raw commands are not sent,
    only the measurements are checked.
    """
    commands = mode not in LATCHED
    for fault in faults:
        if (mode in fault.checked_in and TripMode(fault, lim) > mode
                and fault.check(x, u, lim, commands)):
            return fault
    return None


def HasRecovered(x: list[float], u: SupervisorInputs, lim: SafetyLimits) -> bool:
    """Whether a recoverable mode goes back to ``run`` on this tick."""
    mode = x[S.mode]
    if mode == Mode.STOP_APPROACH:
        return not IsDistanceInvalid(u)
    if mode == Mode.REAPPROACH:
        # Contact felt again under the new latch, the ramp over, and a real
        # contact force (the F/T also feels the tool's own acceleration).
        return (not x[S.reset] and math.isfinite(u.t_contact) and math.isfinite(u.t_impact)
                and u.t_impact >= x[S.trip_time] and u.t >= u.t_impact + lim.ramp_time_s
                and Median3(x[S.F_hist]) >= lim.F_contact_loss_N)
    return False


def SupervisorStep(x: Sequence[float], u: SupervisorInputs, lim: SafetyLimits,
                   faults: Sequence[Fault] = FAULTS) -> list[float]:
    """One tick of the supervisor: its bookkeeping, then the mode (pure).

    Bookkeeping: the last valid q, v (kept when this tick's are not finite);
    the last 3 finite raw normal forces; since when the F/T reading has been
    the same bit for bit, the force below the contact-loss level, and the
    measured force off the command (in contact, after the force filter's
    window).

    Mode: the first fault of the table that trips a more severe mode than the
    current one (:func:`FirstFault`) trips it; in a latched mode nothing else
    changes. Otherwise a recoverable mode goes back to ``run``
    (:func:`HasRecovered`). Every trip sets the reason and trip time and
    counts; the first one is kept. The path is held in every mode but
    ``run``; the transition's latch is reset in ``reapproach`` while the old
    latch remains or until the filtered force has dropped below the contact
    threshold once since the trip (it forgets the old contact; a new light
    touch must not reset the new latch). With ``lim.act`` false the modes
    are tracked and recorded but the path and the latch are never touched.

    Args:
        x: The state (STATE), not modified.
        u: The tick's inputs.
        lim: The limits.
        faults: The fault table (default :data:`FAULTS`).

    Returns:
        The new state, a list (``q_target`` is the last valid q on a trip
        into ``hold`` or ``retract``: the caller adds the retract offset).
    """
    x = list(x)
    t = u.t
    if AllFinite(u.q, u.v):
        x[S.q_valid] = list(u.q)
        x[S.v_valid] = list(u.v)
    if math.isfinite(u.F_normal):
        h = S.F_hist.start
        x[S.F_hist] = [x[h + 1], x[h + 2], u.F_normal]
    in_contact = math.isfinite(u.t_contact)
    wrench = list(u.wrench)
    if not (AllFinite(wrench) and wrench == x[S.ft_last]):
        x[S.same_since], x[S.ft_last] = t, wrench
    x[S.low_since] = (min(x[S.low_since], t) if Median3(x[S.F_hist]) < lim.F_contact_loss_N
                      else math.inf)
    settled = in_contact and t >= u.t_contact + lim.filter_window_s
    off = (math.isfinite(u.F_cmd) and math.isfinite(u.F_filtered)
           and abs(u.F_cmd - u.F_filtered) > lim.ft_mismatch_N)
    x[S.mismatch_since] = min(x[S.mismatch_since], t) if (settled and off) else math.inf

    mode = Mode(int(x[S.mode]))
    new_mode = mode
    fault = FirstFault(x, u, lim, mode, faults)
    if fault is not None:
        new_mode = TripMode(fault, lim)
        x[S.reason], x[S.trip_time] = float(fault.code), t
        x[S.flushed] = False
        x[S.trips] += 1.0
        if x[S.first_reason] == 0:
            x[S.first_reason], x[S.first_trip_time] = float(fault.code), t
        if new_mode in LATCHED:
            x[S.q_target] = x[S.q_valid]
    elif mode in (Mode.STOP_APPROACH, Mode.REAPPROACH) and HasRecovered(x, u, lim):
        new_mode = Mode.RUN
        x[S.reason] = 0.0
        x[S.low_since] = math.inf
    x[S.mode] = float(new_mode)
    act = lim.act
    x[S.hold_path] = act and new_mode != Mode.RUN
    if not u.F_filtered >= lim.contact_force_N:
        x[S.flushed] = True
    old_latch = math.isfinite(u.t_impact) and u.t_impact < x[S.trip_time]
    x[S.reset] = act and new_mode == Mode.REAPPROACH and (old_latch or not x[S.flushed])
    return x


def SafeCommands(x: Sequence[float], u: SupervisorInputs, k_hold: np.ndarray,
                 d_hold: np.ndarray, act: bool = True, hold_torque: np.ndarray | None = None
                 ) -> tuple:
    """The commands sent in the state's mode: (q, tau, stiffness, damping).

    ``run``, ``stop_approach``, ``reapproach`` (and any mode with ``act``
    false): the raw commands (as given, not copied), unless one of them is
    not finite, which is never sent (the hold is sent instead). ``retract``
    and ``hold``: the setpoint ``q_target``, zero additive torque (or
    ``hold_torque``, the LCM interface's torque hold, with the raw
    impedance) and the hold impedance.
    """
    raw_ok = AllFinite(u.q_cmd, u.tau_cmd, u.k_cmd, u.d_cmd)
    latched = x[S.mode] in LATCHED
    if raw_ok and not (act and latched):
        return u.q_cmd, u.tau_cmd, u.k_cmd, u.d_cmd
    q = x[S.q_target] if latched else x[S.q_valid]
    if hold_torque is not None and AllFinite(u.k_cmd, u.d_cmd, hold_torque):
        return q, hold_torque, u.k_cmd, u.d_cmd
    return q, _ZERO7, k_hold, d_hold


_ZERO7 = (0.0,) * 7


def RetractSetpoint(q: np.ndarray, J_v: np.ndarray, n_W: np.ndarray, distance_m: float,
                    joints=POSITIONING_JOINTS) -> np.ndarray:
    """Joint setpoints that move the wrist centre ``distance_m`` along n_W (away from the wall).

    dq = J^-1 (d n) on the positioning joints (J_v: the wrist centre's 3x3
    translational Jacobian with respect to them, least squares if singular);
    the other joints keep q.
    """
    q_out = np.array(q, float)
    dq = np.linalg.lstsq(np.asarray(J_v, float), distance_m * np.asarray(n_W, float),
                         rcond=None)[0]
    q_out[list(joints)] += dq
    return q_out


def HoldTorque(q_target: np.ndarray, q: np.ndarray, v: np.ndarray, k_cmd: np.ndarray,
               k_hold: np.ndarray, zeta_hold: np.ndarray, M_diag: np.ndarray) -> np.ndarray:
    """Additive torques that make the commanded joint impedance the hold's (LCM interface).

    tau = (K_h - k)^+ (q_target - q) - 2 zeta_h sqrt((K_h - k)^+ M_jj) v: the
    spring and KUKA-normalised damper the hold impedance would add on each
    joint commanded softer than it (k = 0 on the torque-controlled joints).
    """
    k_extra = np.maximum(np.asarray(k_hold, float) - np.asarray(k_cmd, float), 0.0)
    damping = 2.0 * np.asarray(zeta_hold, float) * np.sqrt(k_extra * np.asarray(M_diag, float))
    return k_extra * (np.asarray(q_target) - np.asarray(q)) - damping * np.asarray(v)


COMMAND_PORTS = ("joint_position_command", "joint_torque_command", "joint_stiffness",
                 "joint_damping")
# The supervisor's inputs (all but the camera's optional approach_stop), in the
# order of the one vector its tick reads (joined in C++ by SafetySupervisor):
# the raw measurements and the controller's signals, then the raw commands.
SIGNAL_INPUTS = Layout((
    ("joint_position_measured", 7), ("joint_velocity_estimated", 7), ("ft_wrench_S", 6),
    ("F_normal", 1), ("F_filtered", 1), ("F_cmd", 1), ("F_d", 1), ("D_wall", 1),
    ("t_impact", 1), ("t_contact", 1)))
RAW_COMMANDS = Layout((("position_command", 7), ("torque_command", 7), ("stiffness", 7),
                       ("damping", 7)))
SUPERVISOR_INPUTS = SIGNAL_INPUTS + RAW_COMMANDS
_I = SUPERVISOR_INPUTS.indices


class SafetySupervisor(Diagram):
    """The safety supervisor (module docstring): raw commands in, safe commands out.

    Runs at ``control.rate_hz`` (periodic discrete update at offset 0, plus one
    at initialization), one Python callback per tick (:class:`SafetyCheck`):
    :func:`SupervisorStep` on the state vector (STATE, Python floats),
    the retract setpoint on a trip into ``retract`` (:func:`RetractSetpoint`,
    J at the last valid q), then :func:`SafeCommands` into the command
    state. Its inputs reach that callback joined into one vector by a C++
    Selector (SUPERVISOR_INPUTS: one read per tick, not fourteen). Every
    output is a state output port (no callback of its own).

    The arm's model (J for the retract, the mass matrix's diagonal for the
    LCM interface's torque hold) is the controller's one
    (:class:`grinding.model.arm_model.ArmModel`); its plant context is a
    cache entry of the check's Context, used only on those ticks.

    Inputs: the raw measurements (joint_position_measured,
    joint_velocity_estimated, ft_wrench_S), the controller's F_normal (raw),
    F_filtered, F_cmd, F_d, D_wall, t_impact, t_contact, the optional
    approach_stop (the camera's), and the raw commands position_command,
    torque_command, stiffness, damping.

    Outputs: the four commands, ``safety_status`` ([mode, reason, trip_time,
    trips, first_reason, first_trip_time]), ``hold_path`` (the supervisor's
    path hold: 1 in every mode but ``run``, from the tick that trips it on;
    the camera's stop_approach trips ``stop_approach`` on its tick, and the
    controller adds it to this port in C++ so that it reaches the trajectory
    on that very tick) and ``reset_transition``.

    Discrete state (the check's): the state vector (STATE), one group
    per command, and the status, hold and reset groups the outputs show.

    .. pydrake_system::

        name: SafetySupervisor
        input_ports:
        - joint_position_measured
        - joint_velocity_estimated
        - ft_wrench_S
        - F_normal
        - F_filtered
        - F_cmd
        - F_d
        - D_wall
        - t_impact
        - t_contact
        - approach_stop (optional)
        - position_command
        - torque_command
        - stiffness
        - damping
        output_ports:
        - joint_position_command
        - joint_torque_command
        - joint_stiffness
        - joint_damping
        - safety_status
        - hold_path
        - reset_transition
    """

    def __init__(self, scenario: Scenario, model: ArmModel | None = None,
                 reapproach: bool = True, hold_impedance: bool | None = None):
        """
        Args:
            scenario: The safety limits, the wall normal, the hold impedance,
                the initial pose (the last valid one before any measurement).
            model: The controller's arm model (default: one built here).
            reapproach: Contact loss re-approaches (the controller's path
                and transition take hold_path and reset_transition); false
                holds instead.
            hold_impedance: Hold with the hold impedance (simulation) or with
                additive torques at the commanded impedance (the LCM
                interface); default from ``hardware.interface``.
        """
        super().__init__()
        builder = DiagramBuilder()
        check = builder.AddNamedSystem("check", SafetyCheck(
            scenario, model, reapproach, hold_impedance))
        join, joined = AddJoin(builder, SUPERVISOR_INPUTS.pairs, "inputs")
        builder.Connect(joined, check.GetInputPort("u"))
        for name in SIGNAL_INPUTS.names:
            builder.ExportInput(join.GetInputPort(name), name)
        builder.ExportInput(check.GetInputPort("approach_stop"), "approach_stop")
        for name in RAW_COMMANDS.names:
            builder.ExportInput(join.GetInputPort(name), name)
        for name in (*COMMAND_PORTS, "safety_status", "hold_path", "reset_transition"):
            builder.ExportOutput(check.GetOutputPort(name), name)
        builder.BuildInto(self)
        self._check = check

    def limits(self) -> SafetyLimits:
        """The limits checked."""
        return self._check.limits()

    def state(self, context) -> list[float]:
        """The state vector in this diagram's ``context`` (STATE; ``StateFields`` names it)."""
        return self._check.state(self.GetSubsystemContext(self._check, context))


class SafetyCheck(LeafSystem):
    """SafetySupervisor's tick: its state, the check and the safe commands (one callback).

    Input ``u``: SUPERVISOR_INPUTS as one vector; ``approach_stop``
    (optional). Outputs and state: SafetySupervisor's.

    .. pydrake_system::

        name: SafetyCheck
        input_ports:
        - u
        - approach_stop (optional)
        output_ports:
        - joint_position_command
        - joint_torque_command
        - joint_stiffness
        - joint_damping
        - safety_status
        - hold_path
        - reset_transition
    """

    def __init__(self, scenario: Scenario, model: ArmModel | None = None,
                 reapproach: bool = True, hold_impedance: bool | None = None):
        """Args: as :class:`SafetySupervisor`'s."""
        super().__init__()
        model = ArmModel(scenario) if model is None else model
        self._limits = SafetyLimits.FromScenario(scenario, reapproach, model)
        self._k_hold, self._d_hold = HoldImpedance(scenario)
        self._impedance = (scenario.hardware.interface == "simulation") \
            if hold_impedance is None else bool(hold_impedance)
        self._n_W = WallFacePose(scenario.wall).rotation().matrix()[:, 2].copy()
        self._retract = scenario.safety.retract_distance_m
        self._plant = model.plant
        self._wrist = model.handles.wrist_frame
        self._plant_context = DeclarePlantContext(self, model.plant)
        x0 = InitialState(model.q0)

        self._u = self.DeclareVectorInputPort("u", SUPERVISOR_INPUTS.size)
        self._approach_stop = self.DeclareVectorInputPort("approach_stop", 1)

        self._state = self.DeclareDiscreteState(x0)
        # The commands before the first update: the hold at the initial pose.
        self._commands = [self.DeclareDiscreteState(v) for v in (
            x0[S.q_valid], np.zeros(7), self._k_hold, self._d_hold)]
        self._status = self.DeclareDiscreteState(x0[:STATUS_SIZE])
        self._hold = self.DeclareDiscreteState([float(x0[S.hold_path])])
        self._reset = self.DeclareDiscreteState([float(x0[S.reset])])
        period = 1.0 / scenario.control.rate_hz
        update = Timed(self, self._update)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, update)
        self.DeclareInitializationDiscreteUpdateEvent(update)
        for name, group in zip(COMMAND_PORTS, self._commands, strict=True):
            self.DeclareStateOutputPort(name, group)
        self.DeclareStateOutputPort("safety_status", self._status)
        self.DeclareStateOutputPort("hold_path", self._hold)
        self.DeclareStateOutputPort("reset_transition", self._reset)

    def limits(self) -> SafetyLimits:
        """The limits checked."""
        return self._limits

    def state(self, context) -> list[float]:
        """The state vector in ``context`` (STATE; ``StateFields`` names it)."""
        return context.get_discrete_state(self._state).get_value().tolist()

    def _update(self, context, discrete_state) -> None:
        x_old = context.get_discrete_state(self._state).get_value().tolist()
        joined = self._u.Eval(context)
        values = joined.tolist()
        stop = (bool(self._approach_stop.Eval(context)[0] > 0.5)
                if self._approach_stop.HasValue(context) else None)
        t_impact, t_contact = values[_I.t_impact], values[_I.t_contact]
        # The raw commands: numpy (written as they are if sent) and lists (checked).
        raw = [joined[_I.position_command], joined[_I.torque_command], joined[_I.stiffness],
               joined[_I.damping]]
        u = SupervisorInputs(
            context.get_time(), values[_I.joint_position_measured],
            values[_I.joint_velocity_estimated], values[_I.ft_wrench_S], values[_I.F_normal],
            values[_I.F_filtered], values[_I.F_cmd], values[_I.F_d], values[_I.D_wall],
            math.inf if t_impact != t_impact else t_impact,  # NaN: no latch
            math.inf if t_contact != t_contact else t_contact, stop,
            values[_I.position_command], values[_I.torque_command], values[_I.stiffness],
            values[_I.damping])
        x = SupervisorStep(x_old, u, self._limits)
        mode = x[S.mode]
        latched = mode in LATCHED
        if mode != x_old[S.mode] and mode == Mode.RETRACT:
            x[S.q_target] = RetractSetpoint(
                x[S.q_valid], self._Jacobian(context, x[S.q_valid]), self._n_W,
                self._retract).tolist()
        hold_torque = None
        if not self._impedance and latched:
            hold_torque = HoldTorque(x[S.q_target], x[S.q_valid], x[S.v_valid], u.k_cmd,
                                     self._k_hold, self._d_hold,
                                     self._MassDiagonal(context, x[S.q_valid]))
        commands = SafeCommands(x, u, self._k_hold, self._d_hold, self._limits.act, hold_torque)
        discrete_state.set_value(self._state, np.array(x, float))
        given = (u.q_cmd, u.tau_cmd, u.k_cmd, u.d_cmd)
        for group, value, sent, raw_value in zip(self._commands, commands, raw, given,
                                                 strict=True):
            discrete_state.set_value(
                group, sent if value is raw_value else np.asarray(value, float))
        # The status, hold and reset groups only change on a trip or a recovery.
        if (mode != x_old[S.mode] or x[S.reason] != x_old[S.reason]
                or x[S.trips] != x_old[S.trips]):
            discrete_state.set_value(self._status, np.array(x[:STATUS_SIZE], float))
        if x[S.hold_path] != x_old[S.hold_path]:
            discrete_state.set_value(self._hold, np.array([x[S.hold_path]], float))
        if x[S.reset] != x_old[S.reset]:
            discrete_state.set_value(self._reset, np.array([x[S.reset]], float))

    def _Jacobian(self, context, q) -> np.ndarray:
        plant, pc = self._plant, self._plant_context.Eval(context)
        plant.SetPositions(pc, q)
        world = plant.world_frame()
        J = plant.CalcJacobianTranslationalVelocity(
            pc, JacobianWrtVariable.kV, self._wrist, np.zeros(3), world, world)
        return J[:, list(POSITIONING_JOINTS)]

    def _MassDiagonal(self, context, q) -> np.ndarray:
        pc = self._plant_context.Eval(context)
        self._plant.SetPositions(pc, q)
        return self._plant.CalcMassMatrix(pc).diagonal().copy()
