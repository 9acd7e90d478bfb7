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
as in a simulated run. :func:`FrozenGc` freezes Python's cyclic garbage
collector around a run, after the setup: a full collection of the setup's
objects took a tick to 20 ms.
"""

from __future__ import annotations

import contextlib
import gc
import threading
import time

import numpy as np
from drake import lcmt_iiwa_status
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

    Subscribes to ``hardware.status_channel`` after the station's own
    subscribers (so a status is latched before its tick runs). Its
    Simulator's monitor (``RunMonitor``) prints the progress and ends the
    run ``safety.stop_after_s`` after a trip into hold or retract.

    Args:
        scenario: A validated scenario.
        lcm: The bus (DrakeLcmInterface).
        duration_s: Controller time after which it stops commanding (the
            bridge then holds); default the path plus ``settle_time_s``.
        controller: The controller diagram's name (default the paper's).
        progress: Print the progress on stderr.

    Attributes:
        tick_s: Wall time of each status's processing [s].
        failure: Why the controller stopped early (None while it runs).
        done: Whether it has stopped (end reached, safety stop or failed).
        finished: A threading.Event set once it has stopped.
    """

    def __init__(self, scenario: Scenario, lcm, duration_s: float | None = None,
                 controller: str = "smooth", progress: bool = False):
        self.scenario = scenario
        self.loop = BuildLcmClosedLoop(scenario, lcm, controller)
        self.simulator = Simulator(self.loop.diagram)
        context = self.simulator.get_mutable_context()
        InitializeContext(self.loop.diagram, context, scenario)
        self._publisher = self.loop.station.GetSubsystemByName("command_publisher")
        self._publisher_context = self._publisher.GetMyContextFromRoot(context)
        self.end_s = (self.loop.path.duration + scenario.settle_time_s
                      if duration_s is None else duration_s)
        self.monitor = RunMonitor(self.loop.controller, context, scenario, self.end_s,
                                  progress=progress, label="controller ")
        self.simulator.set_monitor(self.monitor)
        self._period = 1.0 / scenario.control.rate_hz
        self._utime0: int | None = None
        self.tick_s: list[float] = []
        self.statuses = 0
        self.commands = 0
        self.failure: str | None = None
        self.done = False
        self.finished = threading.Event()
        lcm.Subscribe(scenario.hardware.status_channel, self._OnStatus)

    @property
    def time_s(self) -> float:
        """The controller's time [s]."""
        return self.simulator.get_context().get_time()

    def _OnStatus(self, data: bytes) -> None:
        if self.done:
            return
        try:
            self._Tick(lcmt_iiwa_status.decode(data).utime)
        except Exception as e:  # noqa: BLE001 (an LCM handler must not throw)
            self.failure = f"{type(e).__name__}: {str(e).splitlines()[0]}"
            self._Stop()

    def _Stop(self) -> None:
        if not self.done:
            self.done = True
            self.monitor.Finish()
            self.finished.set()

    def _Tick(self, utime: int) -> None:
        start = time.perf_counter()
        if self._utime0 is None:
            self._utime0 = utime
            status = self.simulator.Initialize()
            t = 0.0
        else:
            t = (utime - self._utime0) / 1e6
            if t <= self.time_s:
                return  # a repeated or older status
            status = self.simulator.AdvanceTo(t)
        self.simulator.AdvancePendingEvents()
        ticks = t / self._period
        if abs(ticks - round(ticks)) < 1e-6:
            self._publisher.ForcedPublish(self._publisher_context)
            self.commands += 1
        self.tick_s.append(time.perf_counter() - start)
        self.statuses += 1
        if (status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition
                or t >= self.end_s - 1e-9):
            self._Stop()

    def Log(self) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """The logged signals by port name, and their sample times."""
        return ReadLog(self.loop.logger, self.simulator.get_context(), LCM_LOGGED)


@contextlib.contextmanager
def FrozenGc():
    """Python's cyclic GC frozen for a hardware run, after its setup.

    Collects once, then ``gc.freeze()``: the setup's objects (pydrake's,
    numpy's, the diagrams') move to a permanent generation that later
    collections do not traverse, so a collection during the run scans only
    the few objects made since (a full collection of the setup took a tick
    to 20-22 ms). Unfrozen on exit.
    """
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()
