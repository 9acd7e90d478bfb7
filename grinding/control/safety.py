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

Modes (:class:`Mode`, by severity) and what trips them (:class:`Reason`):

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
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ZeroOrderHold

from grinding.config import ContactThreshold, RawForceNoiseBand, Scenario
from grinding.control.opspace import POSITIONING_JOINTS
from grinding.framework.selectors import AddJoin, AddSelectors
from grinding.framework.timing import Timed
from grinding.model.arm_model import ArmModel, DeclarePlantContext
from grinding.model.cell_model import WallFacePose


class Mode(enum.IntEnum):
    """The supervisor's modes, by increasing severity."""

    RUN = 0
    STOP_APPROACH = 1
    REAPPROACH = 2
    RETRACT = 3
    HOLD = 4


class Reason(enum.IntEnum):
    """Why the supervisor tripped (NONE while running)."""

    NONE = 0
    NON_FINITE = 1
    JOINT_POSITION = 2
    JOINT_VELOCITY = 3
    JOINT_TORQUE = 4
    OVERFORCE = 5
    FT_STALE = 6
    FT_MISMATCH = 7
    CONTACT_LOST = 8
    DISTANCE_INVALID = 9
    NO_WALL = 10
    FORCE_ERROR = 11


MODE_NAMES = {m: m.name.lower() for m in Mode}
REASON_NAMES = {r: r.name.lower() for r in Reason}
# The mode each reason leads to.
REASON_MODE = {
    Reason.NON_FINITE: Mode.HOLD, Reason.JOINT_POSITION: Mode.HOLD,
    Reason.JOINT_VELOCITY: Mode.HOLD, Reason.JOINT_TORQUE: Mode.HOLD,
    Reason.OVERFORCE: Mode.RETRACT, Reason.FT_STALE: Mode.RETRACT,
    Reason.FT_MISMATCH: Mode.RETRACT, Reason.CONTACT_LOST: Mode.REAPPROACH,
    Reason.DISTANCE_INVALID: Mode.STOP_APPROACH, Reason.NO_WALL: Mode.HOLD,
    Reason.FORCE_ERROR: Mode.RETRACT,
}
# safety_status output: [mode, reason, trip_time, trips, first_reason, first_trip_time].
STATUS_SIZE = 6


def ReasonName(code: float) -> str | None:
    """The name of a reason code (None for NONE or an unknown code)."""
    try:
        reason = Reason(int(round(code)))
    except (ValueError, OverflowError):
        return None
    return None if reason == Reason.NONE else REASON_NAMES[reason]


@dataclass
class SafetyLimits:
    """What the supervisor checks against, in SI units (vectors over joints 1..7)."""

    F_max: float  # [N]
    F_final: float  # the target force [N]
    force_error: float  # the band above F_d while grinding [N]
    F_contact_loss: float  # [N]
    contact_loss_time: float  # [s]
    ramp_time: float  # w of Eq. 13 [s]
    contact_force: float  # the transition's contact threshold [N]
    max_penetration: float  # [m]
    q_lower: np.ndarray  # [rad], the margin included
    q_upper: np.ndarray
    v_max: np.ndarray  # [rad/s], the fraction included
    tau_max: np.ndarray  # [N.m], the fraction included
    ft_stale_time: float = 0.0  # [s], 0: off
    ft_mismatch: float = 0.0  # [N], 0: off
    ft_mismatch_time: float = 0.0  # [s]
    filter_window: float = 0.2  # the force filter's window [s]
    act: bool = True  # false: only record
    reapproach: bool = True  # false: contact loss holds

    def __post_init__(self):
        # The per-tick checks run on Python floats.
        self.q_lower_list = np.asarray(self.q_lower, float).tolist()
        self.q_upper_list = np.asarray(self.q_upper, float).tolist()
        self.v_max_list = np.asarray(self.v_max, float).tolist()
        self.tau_max_list = np.asarray(self.tau_max, float).tolist()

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
        margin = math.radians(f.joint_limit_margin_deg)
        F, noise = scenario.task.force_N, RawForceNoiseBand(scenario)
        return cls(
            F_max=max(f.max_force_ratio * F, F + noise), F_final=F,
            force_error=max(f.force_error_ratio * F, noise) if f.force_error_ratio > 0 else 0.0,
            F_contact_loss=f.contact_loss_ratio * scenario.task.force_N,
            contact_loss_time=f.contact_loss_time_s, ramp_time=scenario.task.ramp_time_s,
            contact_force=ContactThreshold(scenario),
            max_penetration=f.max_penetration_m,
            q_lower=limits["position_lower"] + margin, q_upper=limits["position_upper"] - margin,
            v_max=f.velocity_limit_fraction * limits["velocity"],
            tau_max=f.torque_limit_fraction * limits["effort"],
            ft_stale_time=f.ft_stale_time_s, ft_mismatch=f.ft_mismatch_N,
            ft_mismatch_time=f.ft_mismatch_time_s,
            filter_window=scenario.gains.filter_samples / scenario.ft_sensor.rate_hz,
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


# The supervisor's memory: one plain vector of discrete state, (field, size).
# safety_status is its first STATUS_SIZE elements.
STATE_LAYOUT = (
    ("mode", 1), ("reason", 1), ("trip_time", 1),  # of the current (or last) trip
    ("trips", 1), ("first_reason", 1), ("first_trip_time", 1),
    ("low_since", 1),  # the force below the contact-loss level since [s]
    ("same_since", 1),  # the F/T reading (ft_last) first seen at [s]
    ("mismatch_since", 1),
    ("F_hist", 3),  # the raw normal force of the last 3 ticks
    ("ft_last", 6), ("q_valid", 7), ("v_valid", 7),
    ("q_target", 7),  # the hold's or the retract's setpoint
    ("hold_path", 1), ("reset", 1),
    ("flushed", 1),  # the force filter has dropped below contact since the trip
)
STATE_SIZE = sum(size for _, size in STATE_LAYOUT)
# Field -> its index (size 1) or slice (vectors) in the state.
STATE_INDEX: dict[str, int | slice] = {}
_start = 0
for _name, _size in STATE_LAYOUT:
    STATE_INDEX[_name] = _start if _size == 1 else slice(_start, _start + _size)
    _start += _size
(_MODE, _REASON, _TRIP_TIME, _TRIPS, _FIRST_REASON, _FIRST_TRIP_TIME, _LOW_SINCE, _SAME_SINCE,
 _MISMATCH_SINCE, _HOLD_PATH, _RESET, _FLUSHED) = (STATE_INDEX[n] for n in (
    "mode", "reason", "trip_time", "trips", "first_reason", "first_trip_time", "low_since",
    "same_since", "mismatch_since", "hold_path", "reset", "flushed"))
_F_HIST, _FT_LAST, _Q_VALID, _V_VALID, _Q_TARGET = (STATE_INDEX[n] for n in (
    "F_hist", "ft_last", "q_valid", "v_valid", "q_target"))
assert STATE_LAYOUT[STATUS_SIZE - 1][0] == "first_trip_time"


def InitialState(q0: Sequence[float]) -> list[float]:
    """The state before any tick: running, no trip, the last valid pose ``q0`` (at rest)."""
    x = [0.0] * STATE_SIZE
    x[_MODE], x[_REASON] = float(Mode.RUN), float(Reason.NONE)
    x[_TRIP_TIME] = x[_FIRST_TRIP_TIME] = math.nan
    x[_FIRST_REASON] = float(Reason.NONE)
    x[_LOW_SINCE] = x[_SAME_SINCE] = x[_MISMATCH_SINCE] = math.inf
    x[_F_HIST] = [math.nan] * 3
    x[_FT_LAST] = [math.nan] * 6
    x[_Q_VALID] = list(map(float, q0))
    x[_Q_TARGET] = list(map(float, q0))
    return x


def StateFields(x: Sequence[float]) -> dict:
    """The state's fields by name (floats, and lists for the vectors): for reading, not per tick."""
    x = list(map(float, x))
    return {name: x[index] for name, index in STATE_INDEX.items()}


def WithFields(x: Sequence[float], **fields) -> list[float]:
    """A copy of the state with some fields replaced (for tests and tools, not per tick)."""
    y = list(map(float, x))
    for name, value in fields.items():
        index = STATE_INDEX[name]
        y[index] = list(map(float, value)) if isinstance(index, slice) else float(value)
    return y


def _finite(*vectors) -> bool:
    """Whether every element of the vectors is finite."""
    # On Python floats: for a few short vectors several times cheaper than numpy's.
    return all(map(math.isfinite, itertools.chain(*vectors)))


def _outside(x: Sequence[float], lower: Sequence[float], upper: Sequence[float]) -> bool:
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


def Grinding(u: SupervisorInputs, lim: SafetyLimits) -> bool:
    """Whether the disc is grinding: latched, and the force ramp (w) is over."""
    return math.isfinite(u.t_impact) and u.t >= u.t_impact + lim.ramp_time


def HardFault(x: list[float], u: SupervisorInputs, lim: SafetyLimits,
              commands: bool = True) -> Reason:
    """The first fault that retracts or holds, on this tick's inputs (NONE if none).

    ``x`` is the state after this tick's bookkeeping (force history, staleness
    and mismatch timers; see :func:`SupervisorStep`). Order: non-finite
    inputs or commands, joint position, velocity and torque limits, the
    overforce (median of the last 3 raw normal forces above F_max), the same
    median above F_d + the force-error band while grinding, a frozen F/T
    reading in contact, the measured force off the commanded one in contact.
    With ``commands`` false (a latched mode, where the raw commands are not
    sent) only the measurements are checked.
    """
    raw = (u.q_cmd, u.tau_cmd, u.k_cmd, u.d_cmd) if commands else ()
    if not _finite(u.q, u.v, u.wrench, *raw):
        return Reason.NON_FINITE
    if _outside(u.q, lim.q_lower_list, lim.q_upper_list):
        return Reason.JOINT_POSITION
    if any(abs(v) > limit for v, limit in zip(u.v, lim.v_max_list, strict=True)):
        return Reason.JOINT_VELOCITY
    if commands and any(abs(tau) >= limit for tau, limit in zip(
            u.tau_cmd, lim.tau_max_list, strict=True)):
        return Reason.JOINT_TORQUE
    F = Median3(x[_F_HIST])
    if F > lim.F_max:
        return Reason.OVERFORCE
    if lim.force_error > 0 and Grinding(u, lim) and math.isfinite(u.F_d) and (
            F > u.F_d + lim.force_error):
        return Reason.FORCE_ERROR
    at_wall = math.isfinite(u.t_impact) or math.isfinite(u.t_contact)
    if lim.ft_stale_time > 0 and at_wall and u.t - x[_SAME_SINCE] >= lim.ft_stale_time - 1e-9:
        return Reason.FT_STALE
    if lim.ft_mismatch > 0 and u.t - x[_MISMATCH_SINCE] >= lim.ft_mismatch_time - 1e-9:
        return Reason.FT_MISMATCH
    return Reason.NONE


def SoftFault(x: list[float], u: SupervisorInputs, lim: SafetyLimits) -> Reason:
    """A recoverable fault in the current mode (NONE if none).

    In ``run``: contact lost while grinding, or the distance invalid before
    contact. In ``reapproach``: the disc beyond the wall face by more than
    ``max_penetration`` without a contact force (median below the
    contact-loss level): no wall there.
    """
    mode = x[_MODE]
    if mode == Mode.RUN:
        if Grinding(u, lim) and u.t - x[_LOW_SINCE] >= lim.contact_loss_time - 1e-9:
            return Reason.CONTACT_LOST
        if DistanceInvalid(u):
            return Reason.DISTANCE_INVALID
    # No wall: deep beyond the face with no real contact force (t_contact
    # alone cannot tell: the F/T also feels the arm's push on the tool).
    if mode == Mode.REAPPROACH and math.isfinite(u.D_wall) and (
            u.D_wall < -lim.max_penetration) and not Median3(x[_F_HIST]) >= lim.F_contact_loss:
        return Reason.NO_WALL
    return Reason.NONE


def DistanceInvalid(u: SupervisorInputs) -> bool:
    """Before contact, the camera stops the approach (or, without one, D_wall is not finite)."""
    if math.isfinite(u.t_impact):
        return False
    if u.approach_stop is not None:
        return bool(u.approach_stop)
    return not math.isfinite(u.D_wall)


def Recovered(x: list[float], u: SupervisorInputs, lim: SafetyLimits) -> bool:
    """Whether a recoverable mode goes back to ``run`` on this tick."""
    mode = x[_MODE]
    if mode == Mode.STOP_APPROACH:
        return not DistanceInvalid(u)
    if mode == Mode.REAPPROACH:
        # Contact felt again under the new latch, the ramp over, and a real
        # contact force (the F/T also feels the tool's own acceleration).
        return (x[_RESET] < 0.5 and math.isfinite(u.t_contact) and math.isfinite(u.t_impact)
                and u.t_impact >= x[_TRIP_TIME] and u.t >= u.t_impact + lim.ramp_time
                and Median3(x[_F_HIST]) >= lim.F_contact_loss)
    return False


def SupervisorStep(x: Sequence[float], u: SupervisorInputs, lim: SafetyLimits) -> list[float]:
    """One tick of the supervisor: its bookkeeping, then the mode (pure).

    Bookkeeping: the last valid q, v (kept when this tick's are not finite);
    the last 3 finite raw normal forces; since when the F/T reading has been
    the same bit for bit, the force below the contact-loss level, and the
    measured force off the command (in contact, after the force filter's
    window).

    Mode: the first hard fault (:func:`HardFault`) escalates to its mode
    (``retract`` or ``hold``) unless the mode is already as severe; in a
    latched mode nothing else changes. Otherwise a recoverable mode goes back
    to ``run`` (:func:`Recovered`), and a soft fault (:func:`SoftFault`) trips
    its mode. Every trip sets the reason and trip time and counts; the first
    one is kept. The path is held in every mode but ``run``; the transition's
    latch is reset in ``reapproach`` while the old latch remains or until the
    filtered force has dropped below the contact threshold once since the
    trip (it forgets the old contact; a new light touch must not reset the
    new latch). With ``lim.act`` false the modes are tracked and
    recorded but the path and the latch are never touched.

    Args:
        x: The state (STATE_LAYOUT), not modified.
        u: The tick's inputs.
        lim: The limits.

    Returns:
        The new state, a list (``q_target`` is the last valid q on a trip
        into ``hold`` or ``retract``: the caller adds the retract offset).
    """
    x = list(x)
    t = u.t
    if _finite(u.q, u.v):
        x[_Q_VALID] = list(u.q)
        x[_V_VALID] = list(u.v)
    if math.isfinite(u.F_normal):
        x[_F_HIST] = [x[_F_HIST.start + 1], x[_F_HIST.start + 2], u.F_normal]
    in_contact = math.isfinite(u.t_contact)
    wrench = list(u.wrench)
    if not (_finite(wrench) and wrench == x[_FT_LAST]):
        x[_SAME_SINCE], x[_FT_LAST] = t, wrench
    x[_LOW_SINCE] = (min(x[_LOW_SINCE], t) if Median3(x[_F_HIST]) < lim.F_contact_loss
                     else math.inf)
    settled = in_contact and t >= u.t_contact + lim.filter_window
    off = (math.isfinite(u.F_cmd) and math.isfinite(u.F_filtered)
           and abs(u.F_cmd - u.F_filtered) > lim.ft_mismatch)
    x[_MISMATCH_SINCE] = min(x[_MISMATCH_SINCE], t) if (settled and off) else math.inf

    mode = Mode(int(x[_MODE]))
    hard = HardFault(x, u, lim, commands=mode not in (Mode.RETRACT, Mode.HOLD))
    new_mode, reason = mode, Reason.NONE
    if hard != Reason.NONE and REASON_MODE[hard] > mode:
        new_mode, reason = REASON_MODE[hard], hard
    elif mode in (Mode.STOP_APPROACH, Mode.REAPPROACH):
        soft = SoftFault(x, u, lim)
        if soft != Reason.NONE:
            new_mode, reason = REASON_MODE[soft], soft
        elif Recovered(x, u, lim):
            new_mode = Mode.RUN
            x[_REASON] = float(Reason.NONE)
            x[_LOW_SINCE] = math.inf
    elif mode == Mode.RUN:
        soft = SoftFault(x, u, lim)
        if soft == Reason.CONTACT_LOST and not lim.reapproach:
            new_mode, reason = Mode.HOLD, soft
        elif soft != Reason.NONE:
            new_mode, reason = REASON_MODE[soft], soft
    if reason != Reason.NONE:
        x[_REASON], x[_TRIP_TIME] = float(reason), t
        x[_FLUSHED] = 0.0
        x[_TRIPS] += 1.0
        if x[_FIRST_REASON] == Reason.NONE:
            x[_FIRST_REASON], x[_FIRST_TRIP_TIME] = float(reason), t
        if new_mode in (Mode.HOLD, Mode.RETRACT):
            x[_Q_TARGET] = x[_Q_VALID]
    x[_MODE] = float(new_mode)
    act = lim.act
    x[_HOLD_PATH] = float(act and new_mode != Mode.RUN)
    if not u.F_filtered >= lim.contact_force:
        x[_FLUSHED] = 1.0
    old_latch = math.isfinite(u.t_impact) and u.t_impact < x[_TRIP_TIME]
    x[_RESET] = float(act and new_mode == Mode.REAPPROACH and (old_latch or x[_FLUSHED] < 0.5))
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
    raw_ok = _finite(u.q_cmd, u.tau_cmd, u.k_cmd, u.d_cmd)
    latched = x[_MODE] in (Mode.RETRACT, Mode.HOLD)
    if raw_ok and not (act and latched):
        return u.q_cmd, u.tau_cmd, u.k_cmd, u.d_cmd
    q = x[_Q_TARGET] if latched else x[_Q_VALID]
    if hold_torque is not None and _finite(u.k_cmd, u.d_cmd, hold_torque):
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




class LastFinite(LeafSystem):
    """FiniteGuard's law: y = [u_1, ..., u_n] if every element is finite, else the last y.

    One input port per guarded signal (``inputs``: (name, size) pairs), so
    that no C++ Multiplexer comes before it (a Multiplexer's output depends
    on time, and everything computed from it would be computed again at
    every step). The output is [y, y - initial]: its second half is what the
    guard's memory keeps (a ZeroOrderHold, whose default is zero), fed back
    as ``last`` (so last + initial is the last y, ``initial`` before any).

    The output's prerequisites are the guarded inputs only, not ``last``:
    y depends on ``last`` only while an input is not finite, and then
    ``last`` does not change (it samples y itself, which is ``last``), so
    the cached y is always this calculation's result. Declaring ``last``
    would make the memory's own sample, at each tick, invalidate y and the
    arm's kinematics after it, computed again before the next measurement
    (the wall-force filter reads them at the F/T's rate).

    .. pydrake_system::

        name: LastFinite
        input_ports:
        - <inputs' names>
        - last
        output_ports:
        - y
    """

    def __init__(self, inputs: tuple[tuple[str, int], ...], initial: np.ndarray):
        super().__init__()
        self._u = [self.DeclareVectorInputPort(name, size) for name, size in inputs]
        n = sum(size for _, size in inputs)
        self._initial = np.asarray(initial, float)
        self._last = self.DeclareVectorInputPort("last", n)
        self._n = n
        self.DeclareVectorOutputPort("y", 2 * n, Timed(self, self._calc),
                                     prerequisites_of_calc={u.ticket() for u in self._u})

    def _calc(self, context, output) -> None:
        values = [port.Eval(context) for port in self._u]
        y = output.get_mutable_value()
        n = self._n
        if all(_finite(u.tolist()) for u in values):
            start = 0
            for u in values:
                y[start:start + u.size] = u
                start += u.size
            y[n:] = y[:n] - self._initial
        else:
            last = self._last.Eval(context)
            y[n:] = last
            y[:n] = last + self._initial


class FiniteGuard(Diagram):
    """Passes measurements through, or their last finite values when one is not finite.

    Output ``y`` = ``u`` (the inputs, concatenated) if every element is
    finite, else the last finite value (``initial`` before any): the
    controller's laws never see a NaN, the supervisor (fed the raw
    measurement) holds. With several inputs (``inputs``), a tick where any
    is not finite holds them all, as the supervisor's last valid state does
    for q and v (the controller guards them with one: ``GuardMeasurements``).

    One Python callback per change of the inputs (:class:`LastFinite`). The
    last finite value is y itself, sampled at each tick of ``rate_hz`` by a
    C++ ZeroOrderHold and fed back.

    .. pydrake_system::

        name: FiniteGuard
        input_ports:
        - u (or the names of ``inputs``)
        output_ports:
        - y
    """

    def __init__(self, size: int, rate_hz: float, initial=None,
                 inputs: tuple[tuple[str, int], ...] | None = None):
        """
        Args:
            size: The size of y (the inputs' sizes add up to it).
            rate_hz: The tick rate of the measurements [Hz].
            initial: y before any finite input (default zeros).
            inputs: (name, size) of the input ports (default one, "u").
        """
        super().__init__()
        inputs = (("u", size),) if inputs is None else tuple(inputs)
        if sum(n for _, n in inputs) != size:
            raise ValueError(f"the inputs' sizes add up to {sum(n for _, n in inputs)}, "
                             f"not {size}")
        initial = np.zeros(size) if initial is None else np.asarray(initial, float)
        if initial.shape != (size,) or not np.all(np.isfinite(initial)):
            raise ValueError(f"initial must be {size} finite values")
        builder = DiagramBuilder()
        leaf = builder.AddNamedSystem("last_finite", LastFinite(inputs, initial))
        ports = AddSelectors(builder, leaf.GetOutputPort("y"),
                             (("y", size), ("from_initial", size)))
        period = 1.0 / rate_hz
        last = builder.AddNamedSystem("last", ZeroOrderHold(period, size))
        builder.Connect(ports["from_initial"], last.get_input_port())
        builder.Connect(last.get_output_port(), leaf.GetInputPort("last"))
        for name, _ in inputs:
            builder.ExportInput(leaf.GetInputPort(name), name)
        builder.ExportOutput(ports["y"], "y")
        builder.BuildInto(self)


COMMAND_PORTS = ("joint_position_command", "joint_torque_command", "joint_stiffness",
                 "joint_damping")
_RAW = ("position_command", "torque_command", "stiffness", "damping")
_SIGNALS = ("F_normal", "F_filtered", "F_cmd", "F_d", "D_wall", "t_impact", "t_contact")
# The supervisor's inputs (all but the camera's optional approach_stop), in the
# order of the one vector its tick reads: joined in C++ by SafetySupervisor.
SUPERVISOR_INPUTS = (
    (("joint_position_measured", 7), ("joint_velocity_estimated", 7), ("ft_wrench_S", 6))
    + tuple((name, 1) for name in _SIGNALS) + tuple((name, 7) for name in _RAW))
_RAW_START = sum(size for _, size in SUPERVISOR_INPUTS[:-len(_RAW)])  # where the commands start
_RAW_STARTS = tuple(_RAW_START + 7 * i for i in range(len(_RAW)))
assert _RAW_START == 27  # q, v, the wrench (20), the 7 signals


class SafetySupervisor(Diagram):
    """The safety supervisor (module docstring): raw commands in, safe commands out.

    Runs at ``control.rate_hz`` (periodic discrete update at offset 0, plus one
    at initialization), one Python callback per tick (:class:`SafetyCheck`):
    :func:`SupervisorStep` on the state vector (STATE_LAYOUT, Python floats),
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

    Discrete state (the check's): the state vector (STATE_LAYOUT), one group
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
        join, joined = AddJoin(builder, SUPERVISOR_INPUTS, "inputs")
        builder.Connect(joined, check.GetInputPort("u"))
        for name, _ in SUPERVISOR_INPUTS[:10]:
            builder.ExportInput(join.GetInputPort(name), name)
        builder.ExportInput(check.GetInputPort("approach_stop"), "approach_stop")
        for name, _ in SUPERVISOR_INPUTS[10:]:
            builder.ExportInput(join.GetInputPort(name), name)
        for name in (*COMMAND_PORTS, "safety_status", "hold_path", "reset_transition"):
            builder.ExportOutput(check.GetOutputPort(name), name)
        builder.BuildInto(self)
        self._check = check

    def limits(self) -> SafetyLimits:
        """The limits checked."""
        return self._check.limits()

    def state(self, context) -> list[float]:
        """The state vector in this diagram's ``context`` (STATE_LAYOUT; ``StateFields``
        names it)."""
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
        h = scenario.hardware
        self._k_hold = np.asarray(h.hold_stiffness_Nm_per_rad, float)
        self._d_hold = np.full(7, h.hold_damping)
        self._impedance = (h.interface == "simulation") if hold_impedance is None \
            else bool(hold_impedance)
        self._n_W = WallFacePose(scenario.wall).rotation().matrix()[:, 2].copy()
        self._retract = scenario.safety.retract_distance_m
        self._plant = model.plant
        self._wrist = model.handles.wrist_frame
        self._plant_context = DeclarePlantContext(self, model.plant)
        x0 = InitialState(model.q0)

        self._u = self.DeclareVectorInputPort("u", sum(n for _, n in SUPERVISOR_INPUTS))
        self._approach_stop = self.DeclareVectorInputPort("approach_stop", 1)

        self._state = self.DeclareDiscreteState(x0)
        # The commands before the first update: the hold at the initial pose.
        self._commands = [self.DeclareDiscreteState(v) for v in (
            x0[_Q_VALID], np.zeros(7), self._k_hold, self._d_hold)]
        self._status = self.DeclareDiscreteState(x0[:STATUS_SIZE])
        self._hold = self.DeclareDiscreteState([x0[_HOLD_PATH]])
        self._reset = self.DeclareDiscreteState([x0[_RESET]])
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
        """The state vector in ``context`` (STATE_LAYOUT; ``StateFields`` names it)."""
        return context.get_discrete_state(self._state).get_value().tolist()

    def _update(self, context, discrete_state) -> None:
        x_old = context.get_discrete_state(self._state).get_value().tolist()
        joined = self._u.Eval(context)
        values = joined.tolist()
        q, v, wrench = values[0:7], values[7:14], values[14:20]
        F_normal, F_filtered, F_cmd, F_d, D_wall, t_impact, t_contact = values[20:_RAW_START]
        stop = (bool(self._approach_stop.Eval(context)[0] > 0.5)
                if self._approach_stop.HasValue(context) else None)
        # The raw commands: numpy (written as they are if sent) and lists (checked).
        raw = [joined[i:i + 7] for i in _RAW_STARTS]
        q_cmd, tau_cmd, k_cmd, d_cmd = (values[i:i + 7] for i in _RAW_STARTS)
        u = SupervisorInputs(
            context.get_time(), q, v, wrench, F_normal, F_filtered, F_cmd, F_d, D_wall,
            math.inf if t_impact != t_impact else t_impact,  # NaN: no latch
            math.inf if t_contact != t_contact else t_contact, stop,
            q_cmd, tau_cmd, k_cmd, d_cmd)
        x = SupervisorStep(x_old, u, self._limits)
        mode = x[_MODE]
        latched = mode in (Mode.RETRACT, Mode.HOLD)
        if mode != x_old[_MODE] and mode == Mode.RETRACT:
            x[_Q_TARGET] = RetractSetpoint(x[_Q_VALID], self._Jacobian(context, x[_Q_VALID]),
                                           self._n_W, self._retract).tolist()
        hold_torque = None
        if not self._impedance and latched:
            hold_torque = HoldTorque(x[_Q_TARGET], x[_Q_VALID], x[_V_VALID], k_cmd,
                                     self._k_hold, self._d_hold,
                                     self._MassDiagonal(context, x[_Q_VALID]))
        commands = SafeCommands(x, u, self._k_hold, self._d_hold, self._limits.act, hold_torque)
        discrete_state.set_value(self._state, np.array(x))
        for group, value, sent, given in zip(self._commands, commands, raw, u[-4:],
                                             strict=True):
            discrete_state.set_value(group, sent if value is given else np.asarray(value, float))
        # The status, hold and reset groups only change on a trip or a recovery.
        if (mode != x_old[_MODE] or x[_REASON] != x_old[_REASON]
                or x[_TRIPS] != x_old[_TRIPS]):
            discrete_state.set_value(self._status, np.array(x[:STATUS_SIZE]))
        if x[_HOLD_PATH] != x_old[_HOLD_PATH]:
            discrete_state.set_value(self._hold, np.array([x[_HOLD_PATH]]))
        if x[_RESET] != x_old[_RESET]:
            discrete_state.set_value(self._reset, np.array([x[_RESET]]))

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
