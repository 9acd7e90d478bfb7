"""A simulated KUKA controller (KRC) that speaks FRI 1.x over UDP.

The simulated grinding cell (``grinding.diagrams.station``, whose emulated
driver is KUKA's joint-impedance law) stepped one FRI cycle at a time: each
cycle it sends a measurement packet (``grinding.hardware.fri_packets``) to the
remote (the bridge) and takes the command packet answering it. Two clocks:

Free-running (:meth:`SimulatedKrc.RunFree`), as a real KRC: the cycles start
on a fixed grid of wall time (``fri_cycle_s`` apart), whatever the remote
does. At each cycle's start it takes the answer to the previous measurement
if the answer arrived in time (the kernel's receive time stamp no later
than one cycle after that measurement was sent), applies it, sends the new
measurement and steps its plant over the cycle. An answer that came late or
not at all is a miss: the previous command stays in force. The command that
answers measurement k is applied from the cycle after it, k + 1 (as in the
lockstep). If its own simulation takes longer than the cycle (the machine
is too busy: no real KRC does that), it starts the next cycle late and
counts an overrun; its deadlines are always one cycle after its own sends,
so the remote is never blamed for it.

Lockstep (:meth:`SimulatedKrc.Run`, for deterministic tests): it waits for
the answer before stepping its plant (up to ``reply_timeout_s`` of wall
time), so the run does not depend on how fast the machine is: the same
scenario gives the same packets. A command is applied from the KRC's next
internal tick (``plant.time_step``) after the measurement it answers: with
the default one plant step per 2 ms cycle, one cycle after it, a cycle more
than in the direct simulation (whose controller samples the state its plant
step has just made).

What the packets hold: q, the drives' torques, the external torques, the
KRC's commanded position (KRL's q(0) plus FRI's offset to the setpoint in
force), the F/T wrench in the KRL reals 1-6 (fx fy fz tx ty tz, in S:
``hardware.ft_source`` "krl"), its clock, state, quality and statistics over
the last 100 cycles (answer rate, mean latency and jitter of the answers,
miss rate, miss counter: friComm.h's tFriIntfStatistics). The Cartesian
frames, Jacobian, mass matrix, gravity and estimated TCP wrench are left
zero (nothing here reads them).

Quality: our model. FRI 1.x's friComm.h gives the facts: the KRC rates the
link in four steps (UNACCEPTABLE: commanding is not allowed; BAD, OK,
PERFECT: commanding is allowed) from its statistics over the last 100
packets; KUKA's thresholds are set on the KRC and not published. Here the
rating is the miss rate over the last 100 cycles (``QualityFromMissRate``;
the cycles before the first count as answered):
PERFECT without a miss, OK up to 10 % missed, BAD up to 20 %, UNACCEPTABLE
beyond, where the KRC leaves command mode for monitor mode and holds the
arm itself (at the position measured then) for the rest of the run. So a
lone lost packet (1 % random loss leaves at most 6 of 100 missed in 99.99 %
of the windows) keeps the link OK, and 5 % random loss sometimes makes it
BAD (the bridge then holds: it commands only from OK up).

The link. ``inject`` (lockstep) sees every packet before it is sent: it
may change it, delay it by a real sleep, or drop it; a ``LinkImpairment``
loses packets (independently, and in bursts) and delays them (jitter), on
127.0.0.1 between this KRC and the bridge. Free-running, ``link`` (a
``LinkImpairment``) loses packets and delays each on a sender thread, so
the KRC's own cycle goes on meanwhile.
"""

from __future__ import annotations

import ctypes
import os
import queue
import socket
import struct
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Multiplexer

from grinding.config import Scenario
from grinding.control.joint_safety import HoldImpedance
from grinding.hardware import fri_packets as fri
from grinding.hardware.latency import LatencyHistogram
from grinding.hardware.signal_spool import SignalSpool
from grinding.model.kinematics import StartPose

STATISTICS_WINDOW = 100  # cycles


# The miss rates (over the last STATISTICS_WINDOW cycles) up to which the link
# is OK and BAD (our model: module docstring).
OK_MISS_RATE = 0.10
BAD_MISS_RATE = 0.20


def QualityFromMissRate(miss_rate: float) -> int:
    """The simulated KRC's FRI quality for a miss rate over the last 100 cycles."""
    if miss_rate <= 0.0:
        return fri.QUALITY_PERFECT
    if miss_rate <= OK_MISS_RATE:
        return fri.QUALITY_OK
    if miss_rate <= BAD_MISS_RATE:
        return fri.QUALITY_BAD
    return fri.QUALITY_UNACCEPTABLE


SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)  # Linux: the kernel's receive time
_TIMESPEC = struct.Struct("@qq")


def PreciseSleeps() -> bool:
    """Asks Linux for a 1 us timer slack in this process (sleeps end within tens of
    microseconds instead of 50 us late or more); False if it cannot."""
    try:
        return ctypes.CDLL(None, use_errno=True).prctl(29, 1000, 0, 0, 0) == 0  # PR_SET_TIMERSLACK
    except (OSError, AttributeError):
        return False


class SimulatedKrc:
    """The simulated cell behind an FRI 1.x UDP endpoint on 127.0.0.1.

    Args:
        scenario: A validated scenario (``hardware.fri_cycle_s`` a multiple
            of ``plant.time_step``).
        remote: The bridge's (host, port).
        station: The simulated cell (``grinding.diagrams.station``), not yet
            part of any diagram.
        initialize: Called with (station, root context) once the KRC's
            simulator exists (e.g. the station's noise seed).
        logged: (port, size) of the station outputs to log at the control
            rate (the ground truth for metrics).
        reply_timeout_s: Wall time to wait for each answer [s].
        inject: Called with (cycle, packet) before each send; it may change
            the packet, delay it (a real sleep: part of the round trip) and
            returns False to drop it (lost on the way: a miss, without
            waiting). E.g. a ``LinkImpairment``.
        hold_stiffness: The KRC's own position hold [N.m/rad] (before the
            first answer and in monitor mode); default the scenario's
            ``hardware.hold_stiffness_Nm_per_rad``.
        host: The KRC's address (any of 127.0.0.0/8).
        spool_dir: If given, the logged outputs go to a file there as the run
            goes (``SignalSpool``), so a long run's memory stays bounded.

    Attributes:
        time_s: The simulated time of the last measurement sent [s] (the
            bridge's clock in a lockstep loopback).
        misses, cycles, state, quality: Statistics, the FRI state and quality.
        quality_counts: Cycles by the FRI quality sent (name -> count).
        round_trip: Send to answer, per answer received [s] (free-running:
            to the kernel's receive time).
        late: Answers that came later than one FRI cycle after their
            measurement (lockstep: it waited for them; free-running: misses).
        overruns: Free-running, cycles the KRC itself started late (its
            simulation took longer than the cycle); overrun_max_s the latest.
    """

    def __init__(self, scenario: Scenario, remote: tuple[str, int], station: Diagram,
                 initialize: Callable[[Diagram, Context], None] | None = None,
                 logged: tuple[tuple[str, int], ...] = (),
                 reply_timeout_s: float = 2.0,
                 inject: Callable[[int, np.ndarray], bool] | None = None,
                 hold_stiffness: np.ndarray | None = None, host: str = "127.0.0.1",
                 spool_dir: str | os.PathLike | None = None):
        self.scenario = scenario
        self._cycle = scenario.hardware.fri_cycle_s
        self._tick = scenario.plant.time_step
        builder = DiagramBuilder()
        self.station = builder.AddNamedSystem("station", station)
        self.logger = None
        self.logged = tuple(logged)
        if self.logged:
            mux = builder.AddNamedSystem("log_mux", Multiplexer([n for _, n in self.logged]))
            for i, (port, _) in enumerate(self.logged):
                builder.Connect(self.station.GetOutputPort(port), mux.get_input_port(i))
            self.logger = LogVectorOutput(mux.get_output_port(), builder,
                                          1.0 / scenario.control.rate_hz)
        self.diagram = builder.Build()
        self.spool = (SignalSpool(self.logger, Path(spool_dir) / "krc_signals.f8")
                      if self.logger is not None and spool_dir is not None else None)
        self.simulator = Simulator(self.diagram)
        context = self.simulator.get_mutable_context()
        if initialize is not None:
            initialize(self.station, context)
        self._context = self.station.GetMyMutableContextFromRoot(context)
        self._q0 = StartPose(scenario)
        k_hold, d_hold = HoldImpedance(scenario)
        if hold_stiffness is not None:
            k_hold = np.asarray(hold_stiffness, float)
        self._hold = (k_hold, d_hold)
        self._Apply(self._q0, np.zeros(7), *self._hold)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, 0))
        self.sock.connect(remote)
        self._timeout = reply_timeout_s
        self._inject = inject
        self.time_s = 0.0
        self.cycles = 0
        self.misses = 0
        self.state = fri.STATE_CMD
        self.quality = fri.QUALITY_PERFECT
        self.quality_counts = {q.name: 0 for q in sorted(fri.Quality, reverse=True)}
        self._seq = 0
        self._last_reply_seq = 0
        self._window: deque[bool] = deque(maxlen=STATISTICS_WINDOW)
        self._latencies: deque[float] = deque(maxlen=STATISTICS_WINDOW)
        self.round_trip = LatencyHistogram()
        self.late = 0
        self.overruns = 0
        self.overrun_max_s = 0.0
        self.failure: str | None = None
        self._next: tuple | None = None

    def _Apply(self, q, tau, k, d) -> None:
        st, c = self.station, self._context
        self._setpoint = np.asarray(q, float).copy()
        st.GetInputPort("joint_position_command").FixValue(c, self._setpoint)
        st.GetInputPort("joint_torque_command").FixValue(c, np.asarray(tau, float))
        st.GetInputPort("joint_stiffness").FixValue(c, np.asarray(k, float))
        st.GetInputPort("joint_damping").FixValue(c, np.asarray(d, float))

    def _Measurement(self) -> np.ndarray:
        st, c = self.station, self._context
        p = fri.NewMeasurement()
        self._seq = (self._seq + 1) & 0xFFFF
        p["head"]["send_seq"] = self._seq
        p["head"]["refl_seq"] = self._last_reply_seq
        w = st.GetOutputPort("ft_wrench_S").Eval(c)
        p["krl"]["real"][fri.KRL_FT_SLICE] = np.concatenate([w[3:], w[:3]])
        intf = p["intf"]
        intf["timestamp_s"] = self.time_s
        intf["state"] = self.state
        intf["quality"] = self.quality
        intf["msr_sample_time_s"] = self._cycle
        intf["cmd_sample_time_s"] = self._cycle
        missed = sum(self._window)
        intf["stat"]["answer_rate"] = 1.0 - missed / STATISTICS_WINDOW
        intf["stat"]["miss_rate"] = missed / STATISTICS_WINDOW
        intf["stat"]["miss_counter"] = self.misses
        if self._latencies:
            intf["stat"]["latency_s"] = float(np.mean(self._latencies))
            intf["stat"]["jitter_s"] = float(np.std(self._latencies))
        robot = p["robot"]
        robot["power"] = fri.ALL_DRIVES_ON
        robot["control"] = fri.CTRL_JNT_IMP
        robot["temperature"] = 30.0
        data = p["data"]
        data["q_msr"] = st.GetOutputPort("joint_position_measured").Eval(c)
        data["q_cmd"] = self._q0
        data["q_cmd_fri_offset"] = self._setpoint - self._q0
        data["tau_msr"] = st.GetOutputPort("joint_torque_measured").Eval(c)
        data["tau_ext"] = st.GetOutputPort("joint_torque_external").Eval(c)
        return p

    def _Rate(self, missed: bool, reply: np.ndarray | None) -> None:
        """One cycle's answer counted: the miss statistics, the quality, the state,
        and the command in force next (``self._next``; None: keep the current)."""
        self.misses += missed
        self._window.append(missed)
        self.cycles += 1
        self.quality = QualityFromMissRate(sum(self._window) / STATISTICS_WINDOW)
        self.quality_counts[fri.Quality(self.quality).name] += 1
        if self.state == fri.STATE_CMD and self.quality == fri.QUALITY_UNACCEPTABLE:
            self.state = fri.STATE_MON
            self.failure = f"FRI quality UNACCEPTABLE at t = {self.time_s:.3f} s: " \
                           "the KRC left command mode and holds the arm"
            q = self.station.GetOutputPort("joint_position_measured").Eval(self._context)
            self._next = (q.copy(), np.zeros(7), *self._hold)
        elif self.state == fri.STATE_CMD and reply is not None:
            cmd = reply["cmd"]
            self._next = tuple(cmd[n].astype(float) for n in
                               ("q", "tau_add", "stiffness", "damping"))
        else:
            self._next = None

    def _Valid(self, data: bytes, seq: int) -> np.ndarray | None | bool:
        """The valid answer to measurement ``seq`` in ``data``; False if ``data``
        answers another one (or is no command packet); None if it answers ``seq``
        but the KRC refuses it."""
        try:
            reply = fri.DecodeCommand(data)
        except fri.FriPacketError:
            return False
        if int(reply["head"]["refl_seq"]) != seq:
            return False  # a late answer to an earlier packet
        self._last_reply_seq = int(reply["head"]["send_seq"])
        cmd = reply["cmd"]
        values = [cmd[name] for name in ("q", "tau_add", "stiffness", "damping")]
        if (int(cmd["flags"]) != fri.CMD_JOINT_IMPEDANCE
                or not all(np.all(np.isfinite(v)) for v in values)):
            return None  # the KRC refuses it
        return reply

    def _AwaitReply(self, seq: int) -> np.ndarray | None:
        """Lockstep: the valid answer to measurement ``seq``, or None (a miss)."""
        deadline = time.monotonic() + self._timeout
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            self.sock.settimeout(remaining)
            try:
                data = self.sock.recv(4096)
            except (TimeoutError, ConnectionRefusedError):
                return None
            reply = self._Valid(data, seq)
            if reply is not False:
                return reply

    def Run(self, end_s: float, stop=None,
            on_cycle: Callable[[int], None] | None = None) -> None:
        """Lockstep: runs cycles until the simulated time reaches ``end_s``.

        (The run's progress is the controller's to report: its monitor,
        ``grinding.diagrams.closed_loop.RunMonitor``.)

        Args:
            end_s: Simulated time to reach [s].
            stop: A threading.Event that ends the run early.
            on_cycle: Called with the cycle's index after each cycle (the
                bridge has answered it: in a loopback, nothing else runs).
        """
        sim = self.simulator
        sim.Initialize()
        steps = round(self._cycle / self._tick)
        k = 0
        while self.time_s < end_s - 1e-9 or k == 0:
            if stop is not None and stop.is_set():
                break
            packet = self._Measurement()
            t_send = time.perf_counter()
            sent = True if self._inject is None else self._inject(k, packet)
            reply = None
            if sent:
                self.sock.send(fri.Encode(packet))
                reply = self._AwaitReply(int(packet["head"]["send_seq"]))
                if reply is not None:
                    latency = time.perf_counter() - t_send
                    self._latencies.append(latency)
                    self.round_trip.Add(latency)
                    self.late += latency > self._cycle
            self._Rate(reply is None, reply)
            # The previous command for one tick, then the new one.
            t_next = (k + 1) * self._cycle
            if steps > 1:
                sim.AdvanceTo(k * self._cycle + self._tick)
            else:
                sim.AdvanceTo(t_next)
            if self._next is not None:
                self._Apply(*self._next)
            if steps > 1:
                sim.AdvanceTo(t_next)
            k += 1
            self.time_s = k * self._cycle
            if self.spool is not None:
                self.spool.MaybeDrain(sim.get_context())
            if on_cycle is not None:
                on_cycle(k - 1)

    def RunFree(self, end_s: float, stop=None, on_cycle: Callable[[int], None] | None = None,
                link: LinkImpairment | None = None, clock: Callable[[], float] = time.monotonic,
                start_in_s: float = 0.05) -> None:
        """Free-running: cycles on a fixed grid of wall time until the simulated time
        reaches ``end_s`` (module docstring).

        Args:
            end_s: Simulated time to reach [s].
            stop: A threading or multiprocessing Event that ends the run early.
            on_cycle: Called with the cycle's index after each cycle's plant step
                (in the KRC's time: keep it short).
            link: Loses and delays the measurement packets (``LinkImpairment``).
            clock: The wall clock [s] (monotonic).
            start_in_s: Wall time before the first cycle [s].
        """
        sim = self.simulator
        sim.Initialize()
        PreciseSleeps()
        self.sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        self.sock.setblocking(False)
        sender = _DelayedSender(self.sock) if link is not None and link.jitter_s else None
        cycle = self._cycle
        steps = round(cycle / self._tick)
        t_next = clock() + start_in_s
        k, awaited = 0, None  # (seq, send time) of the measurement last sent
        try:
            while self.time_s < end_s - 1e-9 or k == 0:
                if stop is not None and stop.is_set():
                    break
                _SleepUntil(t_next, clock)
                late = clock() - t_next
                if late > 0.5 * cycle:  # the KRC itself is late: start again from now
                    self.overruns += 1
                    self.overrun_max_s = max(self.overrun_max_s, late)
                    t_next = clock()
                if awaited is not None:
                    reply = self._Collect(*awaited, clock)
                    self._Rate(reply is None, reply)
                    if self._next is not None:
                        self._Apply(*self._next)
                packet = self._Measurement()
                seq = int(packet["head"]["send_seq"])
                t_send = clock()
                awaited = (seq, t_send)
                if link is None or not link.Drops(k):
                    delay = 0.0 if link is None else link.Delay()
                    if sender is not None and delay > 0:
                        sender.Send(fri.Encode(packet), t_send + delay, clock)
                    else:
                        self.sock.send(fri.Encode(packet))
                for i in range(1, steps + 1):
                    sim.AdvanceTo(k * cycle + i * self._tick)
                k += 1
                self.time_s = k * cycle
                t_next += cycle
                if self.spool is not None:
                    self.spool.MaybeDrain(sim.get_context())
                if on_cycle is not None:
                    on_cycle(k - 1)
            if awaited is not None and not (stop is not None and stop.is_set()):
                _SleepUntil(t_next, clock)
                self._Rate(self._Collect(*awaited, clock) is None, None)
        finally:
            if sender is not None:
                sender.Close()
            self.sock.setblocking(True)

    def _Collect(self, seq: int, t_send: float, clock: Callable[[], float]
                 ) -> np.ndarray | None:
        """Free-running: every datagram received so far; the valid answer to ``seq``
        if the kernel received it within one cycle of ``t_send``, else None (a miss).
        Answers received later, to it or to an earlier one, are counted late."""
        offset = time.time() - clock()  # the kernel stamps in CLOCK_REALTIME
        deadline = t_send + self._cycle
        answer = None
        while True:
            try:
                data, ancillary, _, _ = self.sock.recvmsg(4096, socket.CMSG_SPACE(16))
            except (BlockingIOError, InterruptedError):
                return answer
            except ConnectionRefusedError:
                continue
            stamp = next((_TIMESPEC.unpack(d[:_TIMESPEC.size]) for level, kind, d in ancillary
                          if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS), None)
            received = clock() if stamp is None else stamp[0] + stamp[1] * 1e-9 - offset
            reply = self._Valid(data, seq)
            if reply is False:
                self.late += 1  # an answer to an earlier measurement, after its deadline
                continue
            if reply is None:
                continue
            latency = received - t_send
            self.round_trip.Add(latency)
            if received > deadline:
                self.late += 1
                continue
            self._latencies.append(latency)
            answer = reply

    @property
    def station_context(self):
        """The simulated cell's context (its inputs hold the command in force)."""
        return self._context

    def Log(self, mmap: bool = False) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """The logged station outputs by port name, and their sample times
        (``mmap``: views of the spool's file, if there is one)."""
        if self.spool is not None:
            self.spool.Drain(self.simulator.get_context())
            data, times = self.spool.Load(mmap)
        else:
            log = self.logger.FindLog(self.simulator.get_context())
            data, times = log.data(), log.sample_times()
        out, row = {}, 0
        for port, size in self.logged:
            values = data[row:row + size]
            out[port] = values.T if size > 1 else values[0]
            row += size
        return out, times

    def Close(self) -> None:
        """Closes the socket (the spool, if any, stays open for ``Log``)."""
        self.sock.close()


class LinkImpairment:
    """What a poor link does to the KRC's packets: an ``inject`` hook for ``SimulatedKrc``.

    Loses each packet with probability ``loss``; loses ``burst_length``
    packets in a row every ``burst_every`` cycles (the first burst after
    ``burst_every`` cycles: the bridge has armed by then); delays each packet
    it lets through by a uniform random time in [0, ``jitter_s``], a real
    sleep before the send.

    Args:
        loss: Probability that a packet is lost [0, 1).
        burst_length: Packets per burst (0: no bursts).
        burst_every: Cycles between the starts of two bursts.
        jitter_s: The largest delay [s].
        seed: Of the random draws.

    Attributes:
        dropped: Packets lost so far.
        delay: The delays slept, measured [s].
    """

    def __init__(self, loss: float = 0.0, burst_length: int = 0, burst_every: int = 1000,
                 jitter_s: float = 0.0, seed: int = 0):
        if not 0.0 <= loss < 1.0:
            raise ValueError(f"LinkImpairment: loss must be in [0, 1), got {loss}")
        if burst_length and burst_every <= burst_length:
            raise ValueError("LinkImpairment: burst_every must exceed burst_length")
        self.loss = loss
        self.burst_length = int(burst_length)
        self.burst_every = int(burst_every)
        self.jitter_s = max(0.0, float(jitter_s))
        self._rng = np.random.default_rng(seed)
        self.dropped = 0
        self.delay = LatencyHistogram()

    def Drops(self, cycle: int) -> bool:
        """Whether the packet of ``cycle`` is lost (counted in ``dropped``)."""
        in_burst = (self.burst_length and cycle >= self.burst_every
                    and cycle % self.burst_every < self.burst_length)
        if in_burst or (self.loss and self._rng.random() < self.loss):
            self.dropped += 1
            return True
        return False

    def Delay(self) -> float:
        """The next packet's delay [s] (uniform in [0, jitter_s]; 0 without jitter)."""
        return float(self._rng.uniform(0.0, self.jitter_s)) if self.jitter_s else 0.0

    def __call__(self, cycle: int, packet: np.ndarray) -> bool:
        """The lockstep KRC's ``inject``: False if lost, else after a real sleep of
        the delay."""
        if self.Drops(cycle):
            return False
        if self.jitter_s:
            start = time.perf_counter()
            time.sleep(self.Delay())
            self.delay.Add(time.perf_counter() - start)
        return True


def _SleepUntil(t: float, clock: Callable[[], float]) -> None:
    """Sleeps until ``clock()`` reaches ``t`` (the last 50 us spun)."""
    remaining = t - clock()
    if remaining > 60e-6:
        time.sleep(remaining - 50e-6)
    while clock() < t:
        pass


class _DelayedSender:
    """Sends datagrams at given times from a thread of its own (the link's jitter,
    while the KRC's cycle goes on)."""

    def __init__(self, sock: socket.socket):
        self._sock = sock
        self._queue: queue.Queue = queue.Queue()
        self._thread = threading.Thread(target=self._Serve, name="krc-link", daemon=True)
        self._thread.start()
        self.delay = LatencyHistogram()

    def Send(self, data: bytes, at: float, clock: Callable[[], float]) -> None:
        self._queue.put((data, at, clock))

    def _Serve(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            data, at, clock = item
            _SleepUntil(at, clock)
            try:
                self._sock.send(data)
            except OSError:
                pass
            self.delay.Add(max(0.0, clock() - at))

    def Close(self) -> None:
        self._queue.put(None)
        self._thread.join(timeout=1.0)
