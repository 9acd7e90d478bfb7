"""``grinding-fri-bridge``: between LCM and the KUKA LWR 4+ controller's FRI 1.x.

The KRC sends one measurement packet per FRI cycle (1-100 ms; 2 ms in the
paper) over UDP and counts an answer that is late or missing as a miss; the
bridge answers each with one command packet in joint impedance mode
(``grinding.hardware.fri_packets``), by a deadline inside the cycle:

- joint setpoints and additive torques from the freshest accepted
  ``lcmt_iiwa_command`` (clipped to the soft joint limits and the torque
  limits);
- per-joint stiffness and damping from the configuration: the controller's
  own joint-impedance commands (``grinding.control.wrist_impedance``: zero on the
  positioning joints 1, 2, 4, k_i and d_i on the wrist, high on the locked
  joint E1).

One answer, as named steps (:meth:`FriBridgeCore.OnMeasurement`), each a
method that can be driven alone:

1. **admit**: a datagram from anyone but the KRC is dropped (below);
2. **decode**: a packet that does not parse is not answered; one older than
   the last is ignored; lost packets show as a jump of the sequence counter;
3. **check**: every problem of the packet, with its :class:`Severity`:
   ``UNUSABLE`` data (non-finite, beyond the arm's range, or a jump further
   than the velocity limits allow over the elapsed time, plus a margin:
   ``JUMP_SPEED_MARGIN``) are neither published nor held at; ``HOLD``
   problems (FRI quality below OK, not in command mode, not in joint
   impedance, drives off or in error, a joint beyond its soft limit, the F/T
   force too high or stale, packets lost, silence) forbid commanding;
   ``NO_ARM`` (no fresh command yet) only forbids arming;
4. **publish**: from a usable packet, the F/T wrench (``lcmt_force_torque``,
   if ``hardware.ft_source`` is "krl") and an ``lcmt_iiwa_status`` whose
   ``utime`` counts FRI cycles (the 16-bit sequence counter unwrapped, times
   the cycle: exact, and lost packets show as a jump), whose velocity is the
   backward difference of the measured positions (FRI 1.x reports none), and
   whose ``*_commanded`` fields hold what the KRC is executing (the bridge's
   previous reply);
5. **command**: the commands that arrived are handled (one process with the
   controller: it answers this very status there and then); if the freshest
   does not answer this status or the previous one, the bridge waits for it
   until ``command_wait_fraction`` of the cycle after the packet arrived, and
   never longer;
6. **decide**: arm, hold or go on (below);
7. **reply**: the command packet. Armed, a reply from a command that answers
   neither this status nor the previous one is a stale answer (counted).

Safety. The bridge is WAITING (holding) until a fresh, valid command arrives
with the interface healthy, then ARMED. While armed, a ``HOLD`` problem, or
no fresh command for ``max_missed_cycles`` cycles (a command's age is the
number of FRI cycles since the status it answers), latches a safe HOLD: the
last usable measured position, clipped to the soft limits, with zero
additive torque and the hold stiffness and damping on every joint, logged
with its reason. It resumes only when re-armed (:meth:`FriBridgeCore.Rearm`,
SIGUSR1 for the process), and then only once the data are fresh and valid
again.

The hold is where the arm is. While waiting (and in ``--check``), and
whenever the KRC is not executing the bridge's commands (monitor mode,
drives off), the hold pose follows every usable measurement, so a KRL move
in monitor mode before ``friStart`` is held where it ended; a hold latched
in command mode freezes it. Outside command mode the reply mirrors the KRC's
commanded position, as FRI requires.

Who is heard. The bridge listens on ``hardware.bridge_host`` (127.0.0.1 by
default: nothing outside the machine reaches it until a user names the
interface facing the KRC) and accepts measurement packets from
``hardware.krc_address`` alone, and once it has seen one, from that port
alone (a KRC sends from a fixed port). Every other datagram is dropped before
it is parsed, never answered, and counted by its source (``host:port``) in
the statistics. A KRC whose sequence counter restarts (its FRI reopened)
sends packets that look older than the last one: they are ignored until
``max_missed_cycles`` of them in sequence show the new counter, which the
bridge then follows (a problem for that cycle: armed, it holds).

Only the controller that answers is obeyed (the answer chain). A command is
accepted only when its ``utime`` names a status the bridge published within
the last ``max_missed_cycles`` cycles; any other is dropped, counted
(``unanswered_commands``) and, armed, latches a hold. A single controller's
commands carry strictly increasing ``utime``s; a command whose ``utime`` is
not later than the last one heard means a second source on the command
channel (two controllers, or one started over): the bridge latches a hold,
whatever its state. So does a hold request (a command with no joints and no
torques: ``grinding.hardware.lcm_messages.MakeHoldRequest``), which a
controller sends when it stops early. A re-arm forgets the command stream,
so a controller started after a hold is followed from its first command.

Logging. A hold, a re-arm and the first packet of the KRC are logged once;
warnings that can repeat every packet (strangers, malformed packets,
refused measurements, dropped commands) are logged at their 1st, 10th,
100th, ... occurrence of each kind, with the count.

The bridge tells the KRL program its state in the reply's KRL data: int 1
(``$FRI_FRM_INT[1]``) 0 waiting, 1 armed, 2 hold; bool bit 0 set when armed.

Clocks. The core reads one injected clock (seconds: packet gaps, silences,
the command deadline); the UDP server (:class:`FriBridgeUdp`) times each
reply with a stopwatch of its own, for the statistics only.
"""

from __future__ import annotations

import array
import enum
import ipaddress
import logging
import math
import socket
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from drake import lcmt_force_torque, lcmt_iiwa_command

from grinding.config import Scenario
from grinding.hardware import fri_packets as fri
from grinding.hardware.latency import LatencyHistogram
from grinding.hardware.lcm_messages import (
    EncodeStatus,
    EncodeWrench,
    IsHoldRequest,
    WrenchFromLcm,
)

LOG = logging.getLogger("grinding.hardware.fri_bridge")


class BridgeState(enum.IntEnum):
    """What the bridge sends: holds until armed, forwards while armed."""

    WAITING = 0
    ARMED = 1
    HOLD = 2


class Severity(enum.IntEnum):
    """What a problem of a cycle forbids, by increasing severity."""

    NO_ARM = 1  # arming (an armed bridge goes on)
    HOLD = 2  # commanding: an armed bridge latches its hold
    UNUSABLE = 3  # the measured data too: not published, not a hold pose (and HOLD)


class Problem(NamedTuple):
    """A problem of one cycle: what it forbids, and why (the hold's reason)."""

    severity: Severity
    text: str


# How far beyond the arm's position limits a measurement may lie and still be
# believed (the mechanical stops sit a few degrees past them); anything
# further is a corrupt packet, neither published nor held at.
PLAUSIBLE_BEYOND_LIMIT_RAD = math.radians(5.0)
# A measurement may move each joint by at most its velocity limit x (1 +
# JUMP_SPEED_MARGIN) x the time since the last usable one, plus
# JUMP_SLACK_RAD (the encoders' and float32's resolution): further is a
# forged or corrupt packet (the KRC's own monitoring stops the arm long
# before it moves that fast).
JUMP_SPEED_MARGIN = 0.5
JUMP_SLACK_RAD = 1e-3


@dataclass
class BridgeConfig:
    """Everything the bridge needs, in SI units (vectors over joints 1..7)."""

    cycle_s: float
    max_missed_cycles: int
    command_wait_s: float  # the command's deadline after the packet's arrival [s]
    stiffness: np.ndarray  # commanded joint stiffness [N.m/rad]
    damping: np.ndarray  # commanded normalised damping [-]
    hold_stiffness: np.ndarray
    hold_damping: np.ndarray
    q_lower: np.ndarray  # soft joint limits [rad]
    q_upper: np.ndarray
    q_min: np.ndarray  # the arm's own position limits [rad]: a measurement further
    q_max: np.ndarray  # than PLAUSIBLE_BEYOND_LIMIT_RAD beyond them is corrupt
    v_max: np.ndarray  # the arm's velocity limits [rad/s] (the jump check)
    tau_max: np.ndarray  # additive torque limits [N.m]
    max_contact_force_N: float
    ft_source: str = "krl"
    command_channel: str = "LWR_COMMAND"
    status_channel: str = "LWR_STATUS"
    ft_channel: str = "LWR_FT"
    krc_address: str = "127.0.0.1"  # the only source of measurement packets

    @classmethod
    def FromScenario(cls, scenario: Scenario) -> BridgeConfig:
        """The bridge's configuration from a scenario's hardware section.

        The stiffness and damping are the controller's joint-impedance
        commands for this scenario; the joint limits are the arm model's,
        the soft limits and the hold impedance those the safety supervisor
        shares (``grinding.control.joint_safety``).
        """
        from grinding.control.joint_safety import HoldImpedance, SoftJointLimits
        from grinding.control.wrist_impedance import JointImpedanceCommands
        from grinding.model.cell_model import JointLimits, MakeArmModel

        h = scenario.hardware
        _, k, d = JointImpedanceCommands(scenario)
        plant, handles = MakeArmModel(scenario, with_tool=False)
        limits = JointLimits(plant, handles.arm)
        q_lower, q_upper = SoftJointLimits(limits, h.joint_limit_margin_deg)
        k_hold, d_hold = HoldImpedance(scenario)
        return cls(
            cycle_s=h.fri_cycle_s, max_missed_cycles=h.max_missed_cycles,
            command_wait_s=h.command_wait_fraction * h.fri_cycle_s, stiffness=np.asarray(k, float),
            damping=np.asarray(d, float), hold_stiffness=k_hold, hold_damping=d_hold,
            q_lower=q_lower, q_upper=q_upper,
            q_min=limits["position_lower"], q_max=limits["position_upper"],
            v_max=limits["velocity"], tau_max=np.asarray(h.max_additive_torque_Nm, float),
            max_contact_force_N=h.max_contact_force_N, ft_source=h.ft_source,
            command_channel=h.command_channel, status_channel=h.status_channel,
            ft_channel=h.ft_channel, krc_address=str(ipaddress.IPv4Address(h.krc_address.strip())))

    def __post_init__(self):
        # The per-cycle checks run on Python floats.
        for name in ("stiffness", "damping", "hold_stiffness", "hold_damping", "q_lower",
                     "q_upper", "q_min", "q_max", "v_max", "tau_max"):
            setattr(self, name, np.asarray(getattr(self, name), float))
        self._lists = {name: getattr(self, name).tolist() for name in (
            "stiffness", "damping", "hold_stiffness", "hold_damping", "q_lower", "q_upper",
            "q_min", "q_max", "v_max", "tau_max")}

    def List(self, name: str) -> list[float]:
        """A vector field as a list of Python floats."""
        return self._lists[name]


# ---------------------------------------------------------------------------
# The checks, as plain functions of Python numbers.


def _IsFinite(values: Sequence[float]) -> bool:
    return all(map(math.isfinite, values))


def CommandProblem(msg: lcmt_iiwa_command, num_joints: int = 7) -> str | None:
    """Why a joint command cannot be used, or None."""
    if msg.num_joints != num_joints or len(msg.joint_position) != num_joints:
        return f"command has {msg.num_joints} joint positions, expected {num_joints}"
    if msg.num_torques != num_joints or len(msg.joint_torque) != num_joints:
        return f"command has {msg.num_torques} torques, expected {num_joints}"
    if not _IsFinite(msg.joint_position):
        return "non-finite joint position in the command"
    if not _IsFinite(msg.joint_torque):
        return "non-finite joint torque in the command"
    return None


def IsPlausiblePosition(q: Sequence[float], config: BridgeConfig) -> bool:
    """Whether joint positions [rad] are finite and where the arm can be."""
    slack = PLAUSIBLE_BEYOND_LIMIT_RAD
    return all(math.isfinite(x) and lo - slack <= x <= hi + slack for x, lo, hi in zip(
        q, config.List("q_min"), config.List("q_max"), strict=True))


def MeasurementProblems(m: fri.Measurement, config: BridgeConfig) -> list[Problem]:
    """Why a measurement does not allow commanding (empty if it does).

    The state of the interface and of the robot, then the measured data:
    non-finite or beyond the arm's range (``UNUSABLE``), beyond a soft limit.
    """
    problems = []
    hold, unusable = Severity.HOLD, Severity.UNUSABLE
    if m.quality not in fri.QUALITY_NAMES:
        problems.append(Problem(hold, f"FRI quality {m.quality} is no quality (0-3)"))
    elif m.quality < fri.QUALITY_OK:
        problems.append(Problem(hold, f"FRI quality {fri.QUALITY_NAMES[m.quality]} below OK"))
    if m.state != fri.STATE_CMD:
        problems.append(Problem(hold, f"FRI state {m.state} is not command mode"))
    if m.control != fri.CTRL_JNT_IMP:
        problems.append(Problem(hold, f"KRC control {m.control} is not joint impedance"))
    if m.power & fri.ALL_DRIVES_ON != fri.ALL_DRIVES_ON:
        problems.append(Problem(hold, f"drives off (power 0x{m.power:02x})"))
    if m.error:
        problems.append(Problem(hold, f"drive error 0x{m.error:04x}"))
    for name in ("q_msr", "tau_msr", "tau_ext", "q_cmd", "q_cmd_fri_offset"):
        if not _IsFinite(getattr(m, name)):
            problems.append(Problem(unusable, f"non-finite {name} in the measurement"))
    q = m.q_msr
    if _IsFinite(q):
        if not IsPlausiblePosition(q, config):
            q_min, q_max = config.List("q_min"), config.List("q_max")
            j = max(range(7), key=lambda i: max(q_min[i] - q[i], q[i] - q_max[i]))
            problems.append(Problem(unusable, f"joint {j + 1} at {q[j]:.3g} rad, beyond the "
                                    "arm's range, in the measurement"))
        lower, upper = config.List("q_lower"), config.List("q_upper")
        j = next((i for i in range(7) if not lower[i] <= q[i] <= upper[i]), None)
        if j is not None:
            problems.append(Problem(hold, f"joint {j + 1} at {math.degrees(q[j]):.1f} deg is "
                                    "beyond its soft limit"))
    return problems


def JumpProblem(q: Sequence[float], q_last: Sequence[float], elapsed_s: float,
                config: BridgeConfig) -> Problem | None:
    """An ``UNUSABLE`` problem if a joint moved further from ``q_last`` (the last
    usable measurement, ``elapsed_s`` earlier) than its velocity limit allows,
    plus the margin (``JUMP_SPEED_MARGIN``, ``JUMP_SLACK_RAD``); else None."""
    scale = (1.0 + JUMP_SPEED_MARGIN) * max(elapsed_s, 0.0)
    for j, (x, x0, v) in enumerate(zip(q, q_last, config.List("v_max"), strict=True)):
        allowed = v * scale + JUMP_SLACK_RAD
        if abs(x - x0) > allowed:
            return Problem(Severity.UNUSABLE, (
                f"joint {j + 1} jumped {math.degrees(x - x0):+.2f} deg in "
                f"{elapsed_s * 1000:.0f} ms (at most {math.degrees(allowed):.2f} deg at its "
                "velocity limit), in the measurement"))
    return None


def WrenchProblem(wrench_S: Sequence[float] | None, max_force_N: float) -> str | None:
    """Why an F/T sample [tx ty tz fx fy fz] forbids commanding, or None."""
    if wrench_S is None:
        return "no F/T wrench"
    if not _IsFinite(wrench_S):
        return "non-finite F/T wrench"
    force = math.sqrt(sum(f * f for f in wrench_S[3:]))
    if force > max_force_N:
        return f"contact force {force:.1f} N above {max_force_N:.1f} N"
    return None


def _Clip(values: Sequence[float], lower: Sequence[float], upper: Sequence[float]
          ) -> list[float]:
    return [min(max(v, lo), hi) for v, lo, hi in zip(values, lower, upper, strict=True)]


def ClampCommand(q: Sequence[float], tau: Sequence[float], config: BridgeConfig
                 ) -> tuple[list[float], list[float]]:
    """The setpoints clipped to the soft limits, the torques to their limits."""
    tau_max = config.List("tau_max")
    return (_Clip(q, config.List("q_lower"), config.List("q_upper")),
            _Clip(tau, [-t for t in tau_max], tau_max))


def _Float32(values: Sequence[float]) -> list[float]:
    """The values as the KRC receives them (float32)."""
    return array.array("f", values).tolist()


class _Command(NamedTuple):
    utime: int
    q: tuple[float, ...]
    tau: tuple[float, ...]
    status_cycle: int  # the FRI cycle of the status it answers
    arrival_cycle: int  # the FRI cycle (unwrapped counter) during which it arrived


MAX_SOURCES = 64  # distinct stranger sources counted by name; the rest as OTHER_SOURCES
OTHER_SOURCES = "other sources"
MAX_EVENTS = 1000  # events kept (the oldest are dropped; the counts keep everything)
QUALITY_BINS = tuple(q.name for q in sorted(fri.Quality, reverse=True)) + ("invalid",)
STATE_BINS = tuple(s.name for s in sorted(fri.FriState, reverse=True)) + ("invalid",)


def _Bins(names: tuple[str, ...]) -> dict[str, int]:
    return dict.fromkeys(names, 0)


@dataclass
class BridgeStats:
    """Counters of one bridge, in bounded memory.

    Attributes:
        packets: Measurement packets from the KRC (strangers not included).
        replies: Command packets sent.
        ignored_old: KRC packets not newer than the last one (not answered).
        malformed: KRC packets that do not parse (not answered).
        lost: Measurement packets missing from the sequence.
        resyncs: Times the bridge followed a restarted sequence counter.
        refused: Measurements refused as unusable (non-finite, beyond the
            arm's range, a jump): neither published nor held at.
        clipped: Replies whose setpoints or torques were clipped.
        stale: Armed replies from a command answering neither this status
            nor the previous one (the controller's tick came too late).
        waited: Replies that waited for the command past the packet's handling.
        out_of_order_commands: Commands whose utime is not after the last one's.
        unanswered_commands: Commands whose utime names no status published
            in the last max_missed_cycles cycles (dropped).
        hold_requests: Hold requests heard.
        strangers: Datagrams dropped for their source.
        strangers_by_source: Those by "host:port" (at most MAX_SOURCES names).
        holds, arms: Holds latched and times armed.
        published: Messages the bridge published, by channel.
        quality_counts: KRC packets by FRI quality (QUALITY_BINS), and with
            no valid quality ("invalid"); last_quality the last one's.
        state_counts: KRC packets by FRI state (STATE_BINS).
        krc_statistics: The KRC's own link statistics of its last packet.
        first_rx_s, last_rx_s: The bridge's clock at the first and the last
            KRC packet [s].
        latency: Reply latency (packet in, reply out) [s], timed by the UDP
            server.
    """

    packets: int = 0
    replies: int = 0
    ignored_old: int = 0
    malformed: int = 0
    lost: int = 0
    resyncs: int = 0
    refused: int = 0
    clipped: int = 0
    stale: int = 0
    waited: int = 0
    out_of_order_commands: int = 0
    unanswered_commands: int = 0
    hold_requests: int = 0
    strangers: int = 0
    strangers_by_source: dict[str, int] = field(default_factory=dict)
    holds: int = 0
    arms: int = 0
    published: dict[str, int] = field(default_factory=dict)
    quality_counts: dict[str, int] = field(default_factory=lambda: _Bins(QUALITY_BINS))
    last_quality: int | None = None
    state_counts: dict[str, int] = field(default_factory=lambda: _Bins(STATE_BINS))
    krc_statistics: dict[str, float] = field(default_factory=dict)
    first_rx_s: float | None = None
    last_rx_s: float | None = None
    latency: LatencyHistogram = field(default_factory=LatencyHistogram)

    @property
    def rate_hz(self) -> float:
        """KRC packets per second of the bridge's clock (NaN before two)."""
        if self.packets < 2 or self.last_rx_s is None or self.last_rx_s <= self.first_rx_s:
            return math.nan
        return (self.packets - 1) / (self.last_rx_s - self.first_rx_s)

    def Summary(self) -> dict:
        """Every counter as plain numbers, for metrics.json and reports."""
        return {
            "packets": self.packets, "replies": self.replies, "rate_hz": self.rate_hz,
            "lost": self.lost, "ignored_old": self.ignored_old, "malformed": self.malformed,
            "resyncs": self.resyncs, "refused": self.refused, "clipped": self.clipped,
            "stale": self.stale, "waited": self.waited,
            "out_of_order_commands": self.out_of_order_commands,
            "unanswered_commands": self.unanswered_commands,
            "hold_requests": self.hold_requests, "holds": self.holds,
            "arms": self.arms, "strangers": self.strangers,
            "strangers_by_source": dict(self.strangers_by_source),
            "published": dict(self.published),
            "quality": dict(self.quality_counts), "state": dict(self.state_counts),
            "krc_statistics": dict(self.krc_statistics),
            "reply_latency": self.latency.Summary(),
        }


class RateLimitedLog:
    """Warnings that may repeat every packet, logged at their 1st, 10th, 100th, ... each.

    Counted by kind (a short key); the count is in the line.
    """

    def __init__(self, logger: logging.Logger):
        self._logger = logger
        self.counts: dict[str, int] = {}

    def Warn(self, kind: str, message: str, *args) -> None:
        n = self.counts.get(kind, 0) + 1
        self.counts[kind] = n
        if math.log10(n).is_integer():
            self._logger.warning("FRI bridge: " + message + " (%d of these so far)", *args, n)


class FriBridgeCore:
    """The bridge without sockets: a measurement packet in, a command packet out.

    Args:
        config: The bridge's configuration.
        lcm: A bus with ``Publish``, ``Subscribe`` and ``HandleSubscriptions``
            (a DrakeLcm; ``grinding.hardware.lcm_udp.UdpLcm``): the bridge
            publishes on it and subscribes to it, and handles its messages in
            each answer (in one process with the controller, that is what
            runs the controller's subscribers too).
        clock: Seconds, for the gaps between packets and the command's
            deadline (wall clock by default; the simulated KRC's clock in a
            lockstep loopback, whose ``command_wait_s`` is then 0: in one
            process the answer comes while the bus is handled, or never).
    """

    def __init__(self, config: BridgeConfig, lcm, clock: Callable[[], float] = time.monotonic):
        self.config = config
        self._lcm = lcm
        self._clock = clock
        self._cycle_us = round(config.cycle_s * 1e6)
        self.state = BridgeState.WAITING
        self.hold_reason: str | None = None
        # (status utime, what happened), the last MAX_EVENTS.
        self.events: deque[tuple[int, str]] = deque(maxlen=MAX_EVENTS)
        self.event_count = 0  # events in all (the deque keeps the last MAX_EVENTS)
        self.stats = BridgeStats()
        self.warnings = RateLimitedLog(LOG)
        self._writer = fri.CommandWriter()
        self._krc_port: int | None = None
        self._last_seq: int | None = None
        self._old_seq: int | None = None  # the last of a run of "old" packets in sequence
        self._old_run = 0
        self._cycles = 0
        self._last_rx: float | None = None
        self._q_prev: tuple | None = None  # the last packet's q, if it was usable
        self._plausible: tuple | None = None  # (q, cycle, clock) of the last usable packet
        self._q_hold: list[float] | None = None
        self._published: deque[int] = deque(maxlen=config.max_missed_cycles + 1)
        self._status_cycle: int | None = None  # this cycle's status, if published
        self._previous_status: int | None = None  # the one published before it
        self._command: _Command | None = None
        self._last_heard_utime: int | None = None
        self._command_fault: str | None = None
        self._latch: str | None = None  # a second source or a hold request: holds at once
        self._silence: str | None = None
        self._ft: list[float] | None = None
        self._ft_rx: float | None = None
        self._sent_q: list[float] | None = None  # what the KRC executes (last reply)
        self._sent_tau = [0.0] * 7
        self._send_seq = 0
        self._rearm_requested = False
        lcm.Subscribe(config.command_channel, self._OnCommand)
        if config.ft_source == "lcm":
            lcm.Subscribe(config.ft_channel, self._OnWrench)

    # LCM handlers -----------------------------------------------------------

    def _OnCommand(self, data: bytes) -> None:
        try:
            msg = lcmt_iiwa_command.decode(data)
        except Exception as e:  # noqa: BLE001 (a handler must not throw)
            self._CommandFault(f"undecodable command ({e})")
            return
        channel = self.config.command_channel
        if IsHoldRequest(msg):
            self.stats.hold_requests += 1
            self._latch = self._latch or (
                f"a controller asked for a hold on {channel} (utime {msg.utime})")
            return
        problem = CommandProblem(msg)
        if problem is not None:
            self._CommandFault(problem)
            return
        utime = int(msg.utime)
        last, self._last_heard_utime = self._last_heard_utime, (
            utime if self._last_heard_utime is None else max(utime, self._last_heard_utime))
        if last is not None and utime <= last:
            self.stats.out_of_order_commands += 1
            self._latch = self._latch or (
                f"a second command source on {channel}: utime {utime} after {last} "
                "(another controller?)")
            return
        cycle, rest = divmod(utime, self._cycle_us)
        W = self.config.max_missed_cycles
        if rest or cycle not in self._published or self._cycles - cycle >= W:
            self.stats.unanswered_commands += 1
            self.warnings.Warn("unanswered", "dropped a command of utime %d: it names no status "
                               "published in the last %d cycles", utime, W)
            self._CommandFault(f"a command of utime {utime} on {channel} names no status "
                               f"published in the last {W} cycles (another publisher?)")
            return
        self._command = _Command(utime, msg.joint_position, msg.joint_torque, cycle,
                                 self._cycles)

    def _CommandFault(self, text: str) -> None:
        if self._command_fault is None:
            self._command_fault = text

    def _OnWrench(self, data: bytes) -> None:
        try:
            self._ft = WrenchFromLcm(lcmt_force_torque.decode(data)).tolist()
        except Exception:  # noqa: BLE001
            self._ft = [math.nan] * 6
        self._ft_rx = self._clock()

    def _Publish(self, channel: str, data: bytes) -> None:
        self._lcm.Publish(channel, data)
        self.stats.published[channel] = self.stats.published.get(channel, 0) + 1

    # Who is heard ------------------------------------------------------------

    @property
    def krc_port(self) -> int | None:
        """The port the KRC sends from (None until its first valid packet)."""
        return self._krc_port

    @property
    def hold_pose(self) -> list[float] | None:
        """The position [rad] a hold commands now (None before a usable packet)."""
        return None if self._q_hold is None else list(self._q_hold)

    def Admit(self, source: tuple[str, int] | None) -> bool:
        """Step 1: whether a datagram from ``source`` may be the KRC's (None: the
        caller vouches for it); counts and drops it if not."""
        if source is None:
            return True
        host, port = str(source[0]), int(source[1])
        if host == self.config.krc_address and self._krc_port in (None, port):
            return True
        stats = self.stats
        stats.strangers += 1
        name = f"{host}:{port}"
        if name not in stats.strangers_by_source and len(stats.strangers_by_source) >= MAX_SOURCES:
            name = OTHER_SOURCES
        n = stats.strangers_by_source.get(name, 0) + 1
        stats.strangers_by_source[name] = n
        if math.log10(n).is_integer():  # the 1st, 10th, 100th, ... from each source
            expected = self.config.krc_address + (
                "" if self._krc_port is None else f":{self._krc_port}")
            LOG.warning("FRI bridge: dropped packet %d from %s: not the KRC (%s)", n, name,
                        expected)
        return False

    # The FRI cycle -----------------------------------------------------------

    def Rearm(self) -> bool:
        """Leaves the hold at the next packet; the bridge arms again once data are
        fresh and valid, from the next command on. Ignored (False) unless it is
        holding."""
        if self.state != BridgeState.HOLD:
            LOG.info("FRI bridge: re-arm ignored in state %s", self.state.name)
            return False
        self._rearm_requested = True
        return True

    def OnSilence(self) -> None:
        """Called when no measurement packet came for the status timeout."""
        gap = None if self._last_rx is None else self._clock() - self._last_rx
        if gap is not None and gap >= self.config.max_missed_cycles * self.config.cycle_s:
            self._silence = f"no measurement packet for {gap * 1000:.0f} ms"

    def OnMeasurement(self, data: bytes, source: tuple[str, int] | None = None) -> bytes | None:
        """Answers one measurement packet (None: it must not be answered).

        Args:
            data: The datagram.
            source: Its sender (host, port); a packet from anyone but the KRC
                is dropped and counted. None: the caller vouches for it (an
                in-process KRC).
        """
        if not self.Admit(source):
            return None
        now = self._clock()
        m = self.Decode(data, source)
        if m is None:
            return None
        sequence = self.Sequence(m.send_seq, now)
        if sequence is None:
            return None
        steps, problems = sequence
        self._Record(m, now)
        utime = self._cycles * self._cycle_us
        self._MaybeRearm(utime)
        problems += self.Check(m, steps, now)
        usable = all(p.severity != Severity.UNUSABLE for p in problems)
        self.Publish(m, usable, steps, utime)
        if usable:
            self._Follow(m)
        commanding = _IsCommanding(m)
        wanted = (self.state != BridgeState.HOLD and commanding
                  and all(p.severity < Severity.HOLD for p in problems))
        self.AwaitCommand(now, wait=wanted)
        self.Decide(problems + self.CommandProblems(), utime)
        return self.Reply(m, commanding)

    def Decode(self, data: bytes, source: tuple[str, int] | None = None
               ) -> fri.Measurement | None:
        """Step 2a: the packet's fields, or None (malformed: counted, not answered)."""
        self.stats.packets += 1
        try:
            m = fri.ReadMeasurement(data)
        except fri.FriPacketError as e:
            self.stats.malformed += 1
            self.warnings.Warn("malformed", "ignored a packet: %s", e)
            return None
        if source is not None and self._krc_port is None:
            self._krc_port = int(source[1])
            LOG.info("FRI bridge: the KRC at %s sends from port %d", *source)
        return m

    def Sequence(self, seq: int, now: float) -> tuple[int, list[Problem]] | None:
        """Step 2b: the FRI cycles since the last packet and the link's problems (lost
        packets, a gap on the clock, a restarted counter), or None to ignore the packet."""
        cfg = self.config
        N = cfg.max_missed_cycles
        problems: list[Problem] = []
        if self._last_seq is None:
            steps = 1
        else:
            steps = fri.SequenceDelta(seq, self._last_seq)
            if steps > 0:
                self._old_run = 0
                if steps > 1:
                    self.stats.lost += steps - 1
                if steps - 1 >= N:
                    problems.append(Problem(Severity.HOLD,
                                            f"{steps - 1} measurement packets lost"))
            else:
                restart = self._Restart(seq)
                if restart is None:
                    return None
                steps, problem = restart
                problems.append(problem)
            self._cycles += steps
            if self._last_rx is not None and now - self._last_rx >= N * cfg.cycle_s:
                problems.append(Problem(Severity.HOLD, f"no measurement packet for "
                                        f"{(now - self._last_rx) * 1000:.0f} ms"))
        if self._silence is not None:
            problems.append(Problem(Severity.HOLD, self._silence))
            self._silence = None
        self._last_seq = seq
        self._last_rx = now
        return steps, problems

    def _Restart(self, seq: int) -> tuple[int, Problem] | None:
        """An older packet: a late duplicate (None: ignored), unless the KRC's counter
        restarted, which shows as old packets in sequence."""
        self.stats.ignored_old += 1
        in_sequence = self._old_seq is not None and fri.SequenceDelta(seq, self._old_seq) == 1
        self._old_run = self._old_run + 1 if in_sequence else 1
        self._old_seq = seq
        if self._old_run < self.config.max_missed_cycles:
            return None
        self.stats.resyncs += 1
        steps, self._old_run = self._old_run, 0
        LOG.warning("FRI bridge: the KRC's sequence counter restarted (%d after %d)", seq,
                    self._last_seq)
        return steps, Problem(Severity.HOLD,
                              f"FRI sequence counter restarted ({seq} after {self._last_seq})")

    def _MaybeRearm(self, utime: int) -> None:
        if self._rearm_requested and self.state == BridgeState.HOLD:
            self._rearm_requested = False
            self.state = BridgeState.WAITING
            self.hold_reason = None
            self._command = None  # follow the next command stream from its start
            self._last_heard_utime = None
            self._latch = None
            self._Event((utime, "re-armed: waiting for fresh data"))
            LOG.warning("FRI bridge: re-armed at status utime %d", utime)

    def Check(self, m: fri.Measurement, steps: int, now: float) -> list[Problem]:
        """Step 3: the measurement's problems (``MeasurementProblems``, the jump
        from the last usable packet, the F/T wrench)."""
        cfg = self.config
        problems = MeasurementProblems(m, cfg)
        if self._plausible is not None and all(p.severity != Severity.UNUSABLE
                                               for p in problems):
            q_last, cycle, t = self._plausible
            elapsed = max((self._cycles - cycle) * cfg.cycle_s, now - t)
            jump = JumpProblem(m.q_msr, q_last, elapsed, cfg)
            if jump is not None:
                problems.append(jump)
        if any(p.severity == Severity.UNUSABLE for p in problems):
            self.stats.refused += 1
            text = next(p.text for p in problems if p.severity == Severity.UNUSABLE)
            self.warnings.Warn("refused", "refused a measurement: %s", text)
        wrench = self._Wrench(m)
        if cfg.ft_source == "lcm" and self._ft_rx is not None and \
                now - self._ft_rx >= cfg.max_missed_cycles * cfg.cycle_s:
            problems.append(Problem(Severity.HOLD,
                                    f"no F/T sample for {(now - self._ft_rx) * 1000:.0f} ms"))
        problem = WrenchProblem(wrench, cfg.max_contact_force_N)
        if problem is not None:
            problems.append(Problem(Severity.HOLD, problem))
        return problems

    def _Wrench(self, m: fri.Measurement) -> list[float] | None:
        """[tx ty tz fx fy fz] in S: the KRL reals' (fx fy fz tx ty tz), or the F/T driver's."""
        if self.config.ft_source == "krl":
            ft = m.krl_ft
            return [ft[3], ft[4], ft[5], ft[0], ft[1], ft[2]]
        return self._ft

    def Publish(self, m: fri.Measurement, usable: bool, steps: int, utime: int) -> None:
        """Step 4: the wrench and the status of a usable measurement (nothing from
        unusable data)."""
        cfg = self.config
        self._previous_status, self._status_cycle = (
            self._published[-1] if self._published else None), None
        q = m.q_msr
        if usable:
            q_ipo = [a + b for a, b in zip(m.q_cmd, m.q_cmd_fri_offset, strict=True)]
            if self._q_prev is not None:
                dt = steps * cfg.cycle_s
                v = [(a - b) / dt for a, b in zip(q, self._q_prev, strict=True)]
            else:
                v = [0.0] * 7
            wrench = self._Wrench(m)
            if cfg.ft_source == "krl" and _IsFinite(wrench):
                self._Publish(cfg.ft_channel, EncodeWrench(wrench, utime))
            q_sent = q_ipo if self._sent_q is None else self._sent_q
            self._Publish(cfg.status_channel, EncodeStatus(
                utime, q, v, q_sent, q_ipo, m.tau_msr, self._sent_tau, m.tau_ext))
            self._published.append(self._cycles)
            self._status_cycle = self._cycles
        self._q_prev = q if usable else None

    def _Follow(self, m: fri.Measurement) -> None:
        """A usable measurement: the reference of the jump check, and the hold pose
        while waiting or while the KRC does not execute the bridge's commands."""
        q = m.q_msr
        self._plausible = (q, self._cycles, self._last_rx)
        if self.state == BridgeState.WAITING or not _IsCommanding(m) or self._q_hold is None:
            cfg = self.config
            self._q_hold = _Clip(q, cfg.List("q_lower"), cfg.List("q_upper"))

    def _IsFresh(self) -> bool:
        """Whether the freshest command answers this cycle's status or the one
        published before it (the controller had a cycle to answer that one)."""
        c = self._command
        oldest = self._previous_status if self._previous_status is not None \
            else self._status_cycle
        return c is not None and oldest is not None and c.status_cycle >= oldest

    def AwaitCommand(self, t_rx: float, wait: bool) -> None:
        """Step 5: handles the commands that have arrived; if ``wait`` and none is
        fresh, waits for one until ``t_rx + command_wait_s`` on the clock, never longer
        (blocked on the bus's socket if it can wait less than a millisecond, ``UdpLcm``;
        else polling it)."""
        lcm = self._lcm
        while lcm.HandleSubscriptions(0):
            pass
        if not wait or self.config.command_wait_s <= 0 or self._IsFresh():
            return
        deadline = t_rx + self.config.command_wait_s
        self.stats.waited += 1
        wait = getattr(lcm, "WaitForMessage", None)  # a bus that can wait < 1 ms (UdpLcm)
        while not self._IsFresh():
            remaining = deadline - self._clock()
            if remaining <= 0:
                return
            if wait is not None:
                if wait(remaining):
                    lcm.HandleSubscriptions(0)
            elif not lcm.HandleSubscriptions(0):
                time.sleep(20e-6)

    def CommandProblems(self) -> list[Problem]:
        """The command's problems: a dropped or invalid command (``HOLD``), none or
        one too old (``HOLD``), one not fresh yet (``NO_ARM``)."""
        problems = []
        if self._command_fault is not None:
            problems.append(Problem(Severity.HOLD, self._command_fault))
            self._command_fault = None
        c = self._command
        if c is None:
            problems.append(Problem(Severity.HOLD, "no command yet"))
            return problems
        age = self._cycles - c.status_cycle
        if age >= self.config.max_missed_cycles:
            problems.append(Problem(Severity.HOLD, f"no fresh command for {age} cycles"))
        elif not self._IsFresh():
            problems.append(Problem(Severity.NO_ARM, f"the command answers a status {age} "
                                    "cycles old"))
        return problems

    def Decide(self, problems: list[Problem], utime: int) -> None:
        """Step 6: a second source or a hold request latches a hold whatever the
        state; armed, a ``HOLD`` problem latches it; waiting, a cycle without any
        problem arms."""
        if self._latch is not None:
            reason, self._latch = self._latch, None
            if self.state != BridgeState.HOLD:
                self._Hold(utime, reason)
        elif self.state == BridgeState.ARMED:
            hold = next((p.text for p in problems if p.severity >= Severity.HOLD), None)
            if hold is not None:
                self._Hold(utime, hold)
        elif self.state == BridgeState.WAITING and not problems:
            self.state = BridgeState.ARMED
            self.stats.arms += 1
            self._Event((utime, "armed"))
            LOG.info("FRI bridge: armed at status utime %d", utime)

    def _Event(self, event: tuple[int, str]) -> None:
        self.events.append(event)
        self.event_count += 1

    def _Hold(self, utime: int, reason: str) -> None:
        if self.state != BridgeState.HOLD:
            LOG.warning("FRI bridge: safe hold at status utime %d: %s", utime, reason)
            self._Event((utime, "hold: " + reason))
            self.stats.holds += 1
        self.state = BridgeState.HOLD
        self.hold_reason = reason
        if self._plausible is not None:  # frozen from now on while the KRC executes it
            cfg = self.config
            self._q_hold = _Clip(self._plausible[0], cfg.List("q_lower"), cfg.List("q_upper"))

    def Reply(self, m: fri.Measurement, commanding: bool) -> bytes | None:
        """Step 7: the command packet (None: nothing valid to send)."""
        cfg = self.config
        armed = self.state == BridgeState.ARMED
        if armed:
            command = self._command
            q_out, tau_out = ClampCommand(command.q, command.tau, cfg)
            if q_out != list(command.q) or tau_out != list(command.tau):
                self.stats.clipped += 1
            if not self._IsFresh():
                self.stats.stale += 1
            k_out, d_out = cfg.List("stiffness"), cfg.List("damping")
        else:
            q_ipo = [a + b for a, b in zip(m.q_cmd, m.q_cmd_fri_offset, strict=True)]
            if commanding and self._q_hold is not None:
                q_out = self._q_hold
            elif IsPlausiblePosition(q_ipo, cfg):
                q_out = q_ipo  # mirror the KRC's own setpoint
            elif self._q_hold is not None:
                q_out = self._q_hold
            else:
                return None  # nothing valid to send
            tau_out = [0.0] * 7
            k_out, d_out = cfg.List("hold_stiffness"), cfg.List("hold_damping")
        self._send_seq = (self._send_seq + 1) & 0xFFFF
        packet = self._writer.Write(self._send_seq, m.send_seq, int(self.state), int(armed),
                                    q_out, tau_out, k_out, d_out)
        self._sent_q, self._sent_tau = _Float32(q_out), _Float32(tau_out)
        self.stats.replies += 1
        return packet

    def _Record(self, m: fri.Measurement, now: float) -> None:
        """The KRC's quality, state and own statistics, for the link's report."""
        s = self.stats
        quality = fri.QUALITY_NAMES.get(m.quality, "invalid")
        s.quality_counts[quality] += 1
        s.last_quality = m.quality
        s.state_counts[fri.STATE_NAMES.get(m.state, "invalid")] += 1
        s.krc_statistics = dict(zip(fri.STATISTICS_NAMES, map(float, m.statistics),
                                    strict=True))
        if s.first_rx_s is None:
            s.first_rx_s = now
        s.last_rx_s = now


def _IsCommanding(m: fri.Measurement) -> bool:
    """Whether the KRC executes the remote's commands (command mode, drives on)."""
    return m.state == fri.STATE_CMD and m.power & fri.ALL_DRIVES_ON == fri.ALL_DRIVES_ON


class FriBridgeUdp:
    """The bridge's UDP side: answers the KRC's packets, drops everyone else's.

    Args:
        core: The bridge core (``core.config.krc_address`` names the KRC).
        host, port: Where to listen (the interface facing the KRC; port 0:
            any free one).
        silence_timeout_s: Socket timeout after which the core is told that
            measurements stopped (default ``max_missed_cycles`` cycles).
        stopwatch: Times each reply, packet in to reply out, into
            ``core.stats.latency`` [s] (the statistics' clock, not the core's).

    Raises:
        OSError: If the address cannot be bound.
    """

    def __init__(self, core: FriBridgeCore, host: str, port: int,
                 silence_timeout_s: float | None = None,
                 stopwatch: Callable[[], float] = time.perf_counter):
        self.core = core
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((host, port))
        except OSError:
            self.sock.close()
            raise
        cfg = core.config
        self.sock.settimeout(silence_timeout_s or cfg.max_missed_cycles * cfg.cycle_s)
        self.address = self.sock.getsockname()
        self.send_errors = 0
        self._stopwatch = stopwatch

    def Serve(self, stop: threading.Event, after_packet: Callable[[], None] | None = None
              ) -> None:
        """Answers packets until ``stop`` is set; ``after_packet`` is called after
        each datagram's answer (or silence), out of the reply's time."""
        latency, stopwatch = self.core.stats.latency, self._stopwatch
        while not stop.is_set():
            try:
                data, source = self.sock.recvfrom(4096)
            except TimeoutError:
                self.core.OnSilence()
                if after_packet is not None:
                    after_packet()
                continue
            except OSError:
                if stop.is_set():
                    return
                raise
            t_rx = stopwatch()
            reply = self.core.OnMeasurement(data, source)
            if reply is not None:
                try:
                    self.sock.sendto(reply, source)
                except OSError as e:  # e.g. no route to the KRC for a moment
                    self.send_errors += 1
                    self.core.warnings.Warn("unsent", "reply to %s:%d not sent: %s", *source, e)
                latency.Add(stopwatch() - t_rx)
            if after_packet is not None:
                after_packet()

    def Close(self) -> None:
        """Closes the socket."""
        self.sock.close()


def LinkReport(core: FriBridgeCore, listening: tuple[str, int], seconds: float) -> str:
    """The link's statistics as lines of text (``grinding-fri-bridge --check``)."""
    s, cfg = core.stats, core.config
    port = "" if core.krc_port is None else f" (port {core.krc_port})"
    lines = [f"FRI link over {seconds:g} s on {listening[0]}:{listening[1]}, "
             f"the KRC at {cfg.krc_address}{port}"]
    expected = 1.0 / cfg.cycle_s
    lines.append(f"  packets from the KRC  {s.packets} ({s.rate_hz:.1f} Hz; the FRI cycle "
                 f"{cfg.cycle_s * 1000:g} ms gives {expected:.0f} Hz), replies {s.replies}")
    lines.append(f"  sequence              lost {s.lost}, old {s.ignored_old}, malformed "
                 f"{s.malformed}, counter restarts {s.resyncs}, refused {s.refused}")
    n = max(1, sum(s.quality_counts.values()))
    last = ("none" if s.last_quality is None
            else fri.QUALITY_NAMES.get(s.last_quality, str(s.last_quality)))
    lines.append("  FRI quality           " + ", ".join(
        f"{name} {100 * c / n:.1f} %" for name, c in s.quality_counts.items())
        + f" (last {last})")
    lines.append("  FRI state             " + ", ".join(
        f"{name} {c}" for name, c in s.state_counts.items()))
    k = s.krc_statistics
    if k:
        lines.append(f"  the KRC's statistics  answer rate {k['answer_rate']:.3f}, latency "
                     f"{k['latency_s'] * 1000:.3f} ms, jitter {k['jitter_s'] * 1000:.3f} ms, "
                     f"miss rate {k['miss_rate']:.3f}, misses {int(k['miss_counter'])}")
    hold = core.hold_pose
    if hold is not None:
        lines.append("  hold pose             " + ", ".join(
            f"{math.degrees(x):.2f}" for x in hold) + " deg (the last measured, as held)")
    r = s.latency.Summary()
    lines.append(f"  reply latency         p50 {r['p50_s'] * 1000:.3f} ms, p99 "
                 f"{r['p99_s'] * 1000:.3f} ms, max {r['max_s'] * 1000:.3f} ms")
    lines.append(f"  strangers dropped     {s.strangers}")
    for name, count in sorted(s.strangers_by_source.items(), key=lambda kv: -kv[1]):
        lines.append(f"    {name:22s}{count}")
    return "\n".join(lines)
