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
"""

from __future__ import annotations

import socket
import time
from collections import deque
from collections.abc import Callable

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Multiplexer

from grinding.config import Scenario
from grinding.hardware import fri_packets as fri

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
        inject: Test hook, called with (cycle, packet) before each send; it
            may change the packet and returns False to drop it (lost on the
            way: a miss, without waiting).
        hold_stiffness: The KRC's own position hold [N.m/rad] (before the
            first answer and in monitor mode); default the scenario's
            ``hardware.hold_stiffness_Nm_per_rad``.

    Attributes:
        time_s: The simulated time of the last measurement sent [s] (the
            bridge's clock in a lockstep loopback).
        misses, cycles, state: Statistics and the FRI state.
    """

    def __init__(self, scenario: Scenario, remote: tuple[str, int], station: Diagram,
                 initialize: Callable[[Diagram, Context], None] | None = None,
                 logged: tuple[tuple[str, int], ...] = (),
                 reply_timeout_s: float = 2.0,
                 inject: Callable[[int, np.ndarray], bool] | None = None,
                 hold_stiffness: np.ndarray | None = None):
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
        self.simulator = Simulator(self.diagram)
        context = self.simulator.get_mutable_context()
        if initialize is not None:
            initialize(self.station, context)
        self._context = self.station.GetMyMutableContextFromRoot(context)
        self._q0 = np.radians(scenario.robot.initial_q_deg)
        k_hold = (np.asarray(scenario.hardware.hold_stiffness_Nm_per_rad, float)
                  if hold_stiffness is None else np.asarray(hold_stiffness, float))
        self._hold = (k_hold, np.full(7, scenario.hardware.hold_damping))
        self._Apply(self._q0, np.zeros(7), *self._hold)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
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
        self.reply_latencies_s: list[float] = []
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

    def Run(self, end_s: float, stop=None) -> None:
        """Runs cycles until the simulated time reaches ``end_s``.

        (The run's progress is the controller's to report: its monitor,
        ``grinding.diagrams.closed_loop.RunMonitor``.)

        Args:
            end_s: Simulated time to reach [s].
            stop: A threading.Event that ends the run early.
        """
        sim = self.simulator
        sim.Initialize()
        steps = round(self._cycle / self._tick)
        k = 0
        while self.time_s < end_s - 1e-9 or k == 0:
            if stop is not None and stop.is_set():
                break
            packet = self._Measurement()
            sent = True if self._inject is None else self._inject(k, packet)
            reply = None
            if sent:
                t_send = time.perf_counter()
                self.sock.send(fri.Encode(packet))
                reply = self._AwaitReply(int(packet["head"]["send_seq"]))
                if reply is not None:
                    latency = time.perf_counter() - t_send
                    self._latencies.append(latency)
                    self.reply_latencies_s.append(latency)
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

    @property
    def station_context(self):
        """The simulated cell's context (its inputs hold the command in force)."""
        return self._context

    def Log(self) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """The logged station outputs by port name, and their sample times."""
        data = self.logger.FindLog(self.simulator.get_context())
        out, row = {}, 0
        for port, size in self.logged:
            values = data.data()[row:row + size]
            out[port] = values.T if size > 1 else values[0]
            row += size
        return out, data.sample_times()

    def Close(self) -> None:
        """Closes the socket."""
        self.sock.close()
