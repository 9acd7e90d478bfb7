"""A simulated KUKA controller (KRC) that speaks FRI 1.x over UDP.

The simulated grinding cell (``grinding.diagrams.station``, whose emulated driver is
KUKA's joint-impedance law) stepped one FRI cycle at a time: each cycle it
sends a measurement packet (``grinding.hardware.fri_packets``) to the remote (the
bridge) and waits for the command packet answering it.

Lockstep. The KRC waits for the answer before stepping its plant (up to
``reply_timeout_s`` of wall time), so the run does not depend on how fast
the machine is: the same scenario gives the same packets. A command is
applied from the KRC's next internal tick (``plant.time_step``) after the
measurement it answers: with the default one plant step per 2 ms cycle, one
cycle after it, a cycle more than in the direct simulation (whose controller
samples the state its plant step has just made).

What the packets hold: q, the drives' torques, the external torques, the
KRC's commanded position (KRL's q(0) plus FRI's offset to the setpoint in
force), the F/T wrench in the KRL reals 1-6 (fx fy fz tx ty tz, in S:
``hardware.ft_source`` "krl"), its clock, state, quality and statistics over
the last 100 cycles. The Cartesian frames, Jacobian, mass matrix, gravity
and estimated TCP wrench are left zero (nothing here reads them).

Quality (our model; KUKA's thresholds are configurable on the KRC): PERFECT
without a miss in the last 100 cycles, OK up to 2 % missed, BAD up to 10 %,
UNACCEPTABLE beyond, where the KRC leaves command mode for monitor mode and
holds the arm itself (at the position measured then) for the rest of the run.
A miss is a cycle without a valid answer in time; the KRC then keeps the
previous command.

The link. ``inject`` sees every packet before it is sent: ``LinkImpairment``
loses packets (independently, and in bursts) and delays them by a real
sleep (jitter), on 127.0.0.1 between this KRC and the bridge. The KRC stays
in lockstep (it waits for each answer), so a delay costs wall time only; an
answer later than one FRI cycle is counted in ``late``: a real KRC, which
does not wait, counts it as a miss.
"""

from __future__ import annotations

import os
import socket
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Multiplexer

from grinding.config import Scenario
from grinding.hardware import fri_packets as fri
from grinding.hardware.signal_spool import SignalSpool
from grinding.hardware.timing import LatencyHistogram
from grinding.model.kinematics import StartPose

STATISTICS_WINDOW = 100  # cycles


def QualityFromMissRate(miss_rate: float) -> int:
    """The simulated KRC's FRI quality for a miss rate over the last 100 cycles."""
    if miss_rate <= 0.0:
        return fri.QUALITY_PERFECT
    if miss_rate <= 0.02:
        return fri.QUALITY_OK
    if miss_rate <= 0.10:
        return fri.QUALITY_BAD
    return fri.QUALITY_UNACCEPTABLE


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
        misses, cycles, state: Statistics and the FRI state.
        round_trip: Send to answer, per answered cycle [s].
        late: Answers that took longer than one FRI cycle.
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
        k_hold = (np.asarray(scenario.hardware.hold_stiffness_Nm_per_rad, float)
                  if hold_stiffness is None else np.asarray(hold_stiffness, float))
        self._hold = (k_hold, np.full(7, scenario.hardware.hold_damping))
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
        self._seq = 0
        self._last_reply_seq = 0
        self._window: deque[bool] = deque(maxlen=STATISTICS_WINDOW)
        self._latencies: deque[float] = deque(maxlen=STATISTICS_WINDOW)
        self.round_trip = LatencyHistogram()
        self.late = 0
        self.failure: str | None = None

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
        n = max(1, len(self._window))
        missed = sum(self._window)
        intf["stat"]["answer_rate"] = 1.0 - missed / n
        intf["stat"]["miss_rate"] = missed / n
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

    def _AwaitReply(self, seq: int) -> np.ndarray | None:
        """The valid answer to measurement ``seq``, or None (a miss)."""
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
            try:
                reply = fri.DecodeCommand(data)
            except fri.FriPacketError:
                continue
            if int(reply["head"]["refl_seq"]) != seq:
                continue  # a late answer to an earlier packet
            self._last_reply_seq = int(reply["head"]["send_seq"])
            cmd = reply["cmd"]
            values = [cmd[name] for name in ("q", "tau_add", "stiffness", "damping")]
            if (int(cmd["flags"]) != fri.CMD_JOINT_IMPEDANCE
                    or not all(np.all(np.isfinite(v)) for v in values)):
                return None  # the KRC refuses it
            return reply

    def Run(self, end_s: float, stop=None,
            on_cycle: Callable[[int], None] | None = None) -> None:
        """Runs cycles until the simulated time reaches ``end_s``.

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
            missed = reply is None
            self.misses += missed
            self._window.append(missed)
            self.cycles += 1
            self.quality = QualityFromMissRate(sum(self._window) / len(self._window))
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

    def __call__(self, cycle: int, packet: np.ndarray) -> bool:
        in_burst = (self.burst_length and cycle >= self.burst_every
                    and cycle % self.burst_every < self.burst_length)
        if in_burst or (self.loss and self._rng.random() < self.loss):
            self.dropped += 1
            return False
        if self.jitter_s:
            start = time.perf_counter()
            time.sleep(self._rng.uniform(0.0, self.jitter_s))
            self.delay.Add(time.perf_counter() - start)
        return True
