"""The controller on the LCM station, clocked by the arm's status messages.

On hardware the controller's time is the robot's: ``LcmControllerLoop``
advances the controller diagram to each ``lcmt_iiwa_status``'s time (its
``utime`` less the first one's) and, on a control tick, publishes the
command computed from that very status (``AdvancePendingEvents`` runs the
tick's updates, then the station's forced-publish command publisher). One
status in, one command out, in the order the bus delivers them: the same
sequence of messages gives the same commands, which is what makes a lockstep
loopback deterministic and a log replayable (``ReplayLog``).

The status handler runs inside whatever calls ``HandleSubscriptions`` on the
bus: ``RunOnLcm``'s own loop for a controller process, or the bridge's wait
for the command when both share one process (memq). The run's progress and
its end (the path's end, or the safety stop after a trip) come from the
controller's Simulator monitor (``grinding.diagrams.closed_loop.RunMonitor``),
as in a simulated run.

Only checked messages reach the diagram. The loop listens to the bus itself
and hands the station only a status that is an ``lcmt_iiwa_status`` of 7
joints, no more than ``hardware.max_status_gap_s`` after the last one (an
older or repeated one is ignored), and F/T messages that decode (any other
becomes a NaN wrench: the supervisor holds). It latches each into its
subscriber's value in the Context (``StatusMeasurements``, the wrench)
itself, as the subscriber would on the message's arrival: a message
published to the station's own subscribers would be latched by an
unrestricted update, which copies the whole diagram's state (about 0.15 ms
a tick). Camera frames go through the station's private in-process bus.
A malformed status or a jump in time stops the loop with the reason in
``failure``; a non-finite value reaches the safety supervisor,
which holds (its reason ``non_finite``). Nothing a message holds ends the
process: the run's outputs are written. The commands the station publishes
on the private bus go out on the bus with the ``utime`` of the status they
answer (the answer chain the bridge checks).

One controller at a time. The loop also listens to its own command channel:
a command it did not publish is another controller's. Heard before its own
first command (it listens ``listen_s`` of status time before starting), the
loop refuses to start (``refused``); heard later, it stops commanding, with
the reason in ``failure``, and asks the bridge for a hold at once
(``grinding.hardware.lcm_messages.MakeHoldRequest``). A loop that has
commanded asks for that hold whenever it stops early (a bad message, a
failure); at the path's end it simply stops, and the bridge holds once no
fresh command comes.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections import deque
from pathlib import Path

import numpy as np
from drake import lcmt_force_torque, lcmt_iiwa_command
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator, SimulatorStatus
from pydrake.systems.framework import DiagramBuilder

from grinding.config import Scenario
from grinding.control.trajectory import MakePath
from grinding.diagrams.closed_loop import (
    COMMANDS,
    LOGGED,
    MEASUREMENTS,
    AddSignalLogger,
    ClosedLoop,
    FeedthroughRows,
    ReadLog,
    RunMonitor,
)
from grinding.diagrams.controller import MakeController
from grinding.diagrams.lcm_station import MakeLcmStation
from grinding.diagrams.station import InitializeContext
from grinding.hardware.latency import LatencyHistogram
from grinding.hardware.lcm_messages import (
    IsHoldRequest,
    MakeHoldRequest,
    StatusMeasurements,
    StatusProblem,
    WithUtime,
    WrenchFromLcm,
    WrenchIsWellFormed,
)
from grinding.hardware.signal_spool import SignalSpool
from grinding.model.arm_model import ArmModel

# What the LCM side can log: the controller's signals and the measured ones.
LCM_LOGGED = tuple(entry for entry in LOGGED if not entry[1].startswith("true_"))


def BuildLcmClosedLoop(scenario: Scenario, lcm, controller: str = "smooth") -> ClosedLoop:
    """The LCM station and the controller, connected port by port, plus a logger.

    ``controller`` names the controller diagram, as in
    ``grinding.diagrams.closed_loop.BuildClosedLoop``. After building, call
    ``grinding.diagrams.station.InitializeContext`` once on the root context
    (``LcmControllerLoop`` does).
    """
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeLcmStation(scenario, lcm))
    model = ArmModel(scenario)
    path = MakePath(scenario, model)
    controller = builder.AddNamedSystem(
        "controller", MakeController(scenario, controller=controller, path=path, model=model))
    for name in COMMANDS:
        builder.Connect(controller.GetOutputPort(name), station.GetInputPort(name))
    for name in MEASUREMENTS:
        builder.Connect(station.GetOutputPort(name), controller.GetInputPort(name))
    logger = AddSignalLogger(builder, {"station": station, "controller": controller},
                             LCM_LOGGED, scenario.control.rate_hz,
                             FeedthroughRows(controller, LCM_LOGGED))
    diagram = builder.Build()
    diagram.set_name("grinding_lcm_closed_loop")
    return ClosedLoop(diagram, station, controller, logger, path, LCM_LOGGED)


class LcmControllerLoop:
    """Runs the controller diagram one status message at a time.

    Subscribes to ``hardware.status_channel`` (and the F/T and camera
    channels) on ``lcm`` and forwards what passes its checks to the
    station's private bus (module docstring). Its Simulator's monitor
    (``RunMonitor``) prints the progress and ends the run
    ``safety.stop_after_s`` after a trip into hold or retract.

    Args:
        scenario: A validated scenario.
        lcm: The bus to the bridge (a DrakeLcm, or anything with ``Publish``,
            ``Subscribe`` and ``HandleSubscriptions``).
        duration_s: Controller time after which it stops commanding (the
            bridge then holds); default the path plus ``settle_time_s``.
        controller: The controller diagram's name (default the paper's).
        listen_s: Status time to listen to the command channel before the
            first command [s] (0: start at the first status).
        spool_dir: If given, the logged signals go to a file there as the
            run goes (``SignalSpool``), so a long run's memory stays bounded.
        progress: Print the progress on stderr.

    Attributes:
        tick: Wall time of each status's processing [s].
        failure: Why the controller stopped early (None while it runs).
        refused: Why it did not start (another controller's command heard
            while listening), or None.
        foreign_commands: Commands heard on the channel that it did not send.
        refused_statuses: Statuses refused (malformed, a jump in time).
        hold_requests: Hold requests it sent (0 or 1).
        done: Whether it has stopped (end reached, safety stop or failed).
        finished: A threading.Event set once it has stopped.
    """

    def __init__(self, scenario: Scenario, lcm, duration_s: float | None = None,
                 controller: str = "smooth", listen_s: float = 0.0,
                 spool_dir: str | os.PathLike | None = None, progress: bool = False):
        self.scenario = scenario
        h = scenario.hardware
        self._bus = lcm
        self._inner = DrakeLcm("memq://")  # the station's: only checked messages
        self.loop = BuildLcmClosedLoop(scenario, self._inner, controller)
        self.simulator = Simulator(self.loop.diagram)
        context = self.simulator.get_mutable_context()
        InitializeContext(self.loop.diagram, context, scenario)
        self._publisher = self.loop.station.GetSubsystemByName("command_publisher")
        self._publisher_context = self._publisher.GetMyContextFromRoot(context)
        self._latched = {name: self.loop.station.GetSubsystemByName(name)
                         .GetMyMutableContextFromRoot(context)
                         for name in ("status_subscriber", "ft_subscriber")}
        self.end_s = (self.loop.path.duration + scenario.settle_time_s
                      if duration_s is None else duration_s)
        self.monitor = RunMonitor(self.loop.controller, context, scenario, self.end_s,
                                  progress=progress, label="controller ")
        self.simulator.set_monitor(self.monitor)
        self._period = 1.0 / scenario.control.rate_hz
        self._max_gap_us = round(h.max_status_gap_s * 1e6)
        self._utime0: int | None = None
        self._last_utime: int | None = None  # of the last status ticked
        self._status_utime: int | None = None  # of the status being answered
        self._listen_s = listen_s
        self._listen_from: int | None = None
        self._own: deque[int] = deque(maxlen=256)  # our commands' utimes, not heard back yet
        self._hold_utime: int | None = None  # our hold request's
        self.spool = (SignalSpool(self.loop.logger, Path(spool_dir) / "controller_signals.f8")
                      if spool_dir is not None else None)
        # Each status's tick [s]: wall time, and this thread's CPU time (the
        # controller's own work, without the time other processes held the core).
        self.tick = LatencyHistogram()
        self.tick_cpu = LatencyHistogram()
        self.statuses = 0
        self.commands = 0
        self.foreign_commands = 0
        self.refused_statuses = 0
        self.hold_requests = 0
        self.failure: str | None = None
        self.refused: str | None = None
        self.done = False
        self.finished = threading.Event()
        lcm.Subscribe(h.ft_channel, self._OnWrench)
        if scenario.camera.enabled:
            lcm.Subscribe(h.camera_channel, lambda data: self._inner.Publish(
                h.camera_channel, data))
        lcm.Subscribe(h.status_channel, self._OnStatus)
        lcm.Subscribe(h.command_channel, self._OnCommand)
        self._inner.Subscribe(h.command_channel, self._OnStationCommand)

    @property
    def time_s(self) -> float:
        """The controller's time [s]."""
        return self.simulator.get_context().get_time()

    @property
    def start_utime(self) -> int | None:
        """The utime of the status its time starts at (None before the first)."""
        return self._utime0

    def _Latch(self, subscriber: str, value: np.ndarray) -> None:
        """Sets the station's ``subscriber``'s latched value (what its serializer keeps)."""
        self._latched[subscriber].get_mutable_abstract_state(0).set_value(value)

    def _OnWrench(self, data: bytes) -> None:
        self._Latch("ft_subscriber", WrenchFromLcm(lcmt_force_torque.decode(data))
                    if WrenchIsWellFormed(data) else np.full(6, math.nan))

    def _OnStatus(self, data: bytes) -> None:
        if self.done:
            return
        try:
            utime, problem = StatusProblem(data)
            if problem is not None:
                self.refused_statuses += 1
                self._Fault(f"refused a status on {self.scenario.hardware.status_channel}: "
                            f"{problem}")
                return
            if self._utime0 is None and self._listen_s > 0:
                if self._listen_from is None:
                    self._listen_from = utime
                if (utime - self._listen_from) / 1e6 < self._listen_s:
                    return  # still listening for another controller
            if self._last_utime is not None:
                if utime <= self._last_utime:
                    return  # a repeated or older status
                if utime - self._last_utime > self._max_gap_us:
                    self.refused_statuses += 1
                    self._Fault(f"refused a status of utime {utime}: "
                                f"{(utime - self._last_utime) / 1e6:.3f} s after the last "
                                f"({self._last_utime}), beyond hardware.max_status_gap_s")
                    return
            self._Latch("status_subscriber", StatusMeasurements(data))
            if self.scenario.camera.enabled:
                self._inner.HandleSubscriptions(0)  # the camera's subscriber latches a frame
            self._Tick(utime)
        except (Exception, SystemExit) as e:  # noqa: BLE001 (an LCM handler must not throw,
            # nor end the process: some of pydrake's receivers exit on a malformed message)
            self._Fault(f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}")

    def _Fault(self, reason: str) -> None:
        """Stops early with ``reason``; asks the bridge for a hold if it has commanded."""
        if self.done:
            return
        self.failure = reason
        if self.commands and self._hold_utime is None:
            self._hold_utime = self._last_utime if self._last_utime is not None else 0
            self.hold_requests += 1
            self._bus.Publish(self.scenario.hardware.command_channel,
                              MakeHoldRequest(self._hold_utime).encode())
        self._Stop()

    def _Stop(self) -> None:
        if not self.done:
            self.done = True
            self.monitor.Finish()
            self.finished.set()

    def _OnCommand(self, data: bytes) -> None:
        try:
            msg = lcmt_iiwa_command.decode(data)
        except Exception:  # noqa: BLE001 (not ours either way)
            msg = None
        if msg is not None:
            if IsHoldRequest(msg) and msg.utime == self._hold_utime:
                return  # our own hold request, heard back
            if msg.utime in self._own:  # our own, heard back (each is heard once)
                self._own.remove(msg.utime)
                return
        utime = None if msg is None else msg.utime
        self.foreign_commands += 1
        if self.done:
            return
        channel = self.scenario.hardware.command_channel
        if self._utime0 is None:
            self.refused = (f"another controller is commanding on {channel} (heard a command "
                            f"of utime {utime}); stop it before starting this one")
            self.failure = self.refused
            self._Stop()
            return
        self._Fault(f"another controller's command heard on {channel} at controller time "
                    f"{self.time_s:.3f} s; stopped commanding and asked the bridge to hold")

    def _OnStationCommand(self, data: bytes) -> None:
        """The station's command, out on the bus with the utime of the status it answers."""
        utime = self._status_utime
        self._own.append(utime)
        self.commands += 1
        self._bus.Publish(self.scenario.hardware.command_channel, WithUtime(data, utime))

    def _Tick(self, utime: int) -> None:
        start, start_cpu = time.perf_counter(), time.thread_time()
        if self._utime0 is None:
            self._utime0 = utime
            status = self.simulator.Initialize()
            t = 0.0
        else:
            t = (utime - self._utime0) / 1e6
            status = self.simulator.AdvanceTo(t)
        self._last_utime = self._status_utime = utime
        self.simulator.AdvancePendingEvents()
        ticks = t / self._period
        if abs(ticks - round(ticks)) < 1e-6:
            self._publisher.ForcedPublish(self._publisher_context)
            self._inner.HandleSubscriptions(0)  # out on the bus (_OnStationCommand)
        self.tick.Add(time.perf_counter() - start)
        self.tick_cpu.Add(time.thread_time() - start_cpu)
        self.statuses += 1
        if self.spool is not None:  # after the command went out
            self.spool.MaybeDrain(self.simulator.get_context())
        if (status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition
                or t >= self.end_s - 1e-9):
            self._Stop()

    def Log(self, mmap: bool = False) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """The logged signals by port name, and their sample times (``mmap``:
        views of the spool's file, if there is one)."""
        return ReadLog(self.loop.logger, self.simulator.get_context(), LCM_LOGGED,
                       spool=self.spool, mmap=mmap)
