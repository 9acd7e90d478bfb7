"""The closed loop: the controller wired to the station through its ports, plus a logger.

``BuildClosedLoop`` connects the controller to the station through the
station's exported ports only (the same names the hardware interface
exports), with the fault layers of ``grinding.cell.faults`` in between when
asked, and logs ``LOGGED`` at the control rate. ``grinding.evaluation.run``
runs it and writes its outputs; :class:`RunMonitor` ends a run and reports
its progress from the Simulator's monitor, so one ``AdvanceTo`` runs it.

A closed loop by hand::

    loop = BuildClosedLoop(scenario)
    simulator = Simulator(loop.diagram)
    InitializeContext(loop.diagram, simulator.get_mutable_context(), scenario)  # once
    simulator.set_monitor(RunMonitor(loop.controller, simulator.get_context(), scenario, end_s))
    simulator.AdvanceTo(end_s)

(``InitializeContext``: grinding.diagrams.station, the only call needed
after building: the seed of every random source and the locked joint.)
"""

from __future__ import annotations

import contextlib
import math
import sys
import time
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.framework import Diagram, DiagramBuilder, EventStatus
from pydrake.systems.primitives import LogVectorOutput, Multiplexer, ZeroOrderHold

from grinding.cell.faults import (
    CommandDelay,
    ControllerScenario,
    ImageFault,
    MeasurementFaults,
)
from grinding.config import Scenario, ScenarioError
from grinding.control.safety import Mode
from grinding.control.trajectory import MakePath
from grinding.diagrams.controller import MakeController
from grinding.diagrams.station import MakeGrindingStation
from grinding.framework.selectors import AddConcatenation, AddSelectors
from grinding.model.arm_model import ArmModel

COMMANDS = ("joint_position_command", "joint_torque_command", "joint_stiffness",
            "joint_damping")
MEASUREMENTS = ("joint_position_measured", "joint_velocity_estimated", "ft_wrench_S")
# The smooth controller's optional inputs (runtime_inputs=True): the force target [N]
# and the path's speed scale [-].
RUNTIME_INPUTS = ("F_final", "speed_scale")

# What is logged, at the control rate: (subsystem, port, size).
LOGGED = (
    ("controller", "r_d", 3), ("controller", "r_d_dot", 3), ("controller", "segment", 1),
    ("controller", "p_disc_W", 3), ("controller", "v_disc_W", 3),
    ("controller", "D_wall", 1), ("controller", "S_f", 1), ("controller", "S_v", 1),
    ("controller", "t_impact", 1), ("controller", "t_contact", 1), ("controller", "F_normal", 1),
    ("controller", "F_filtered", 1), ("controller", "F_d", 1), ("controller", "F_cmd", 1),
    ("station", "ft_wrench_S", 6), ("station", "joint_torque_measured", 7),
    ("station", "joint_torque_external", 7), ("station", "true_contact_force_W", 3),
    ("station", "true_contact_moment_W", 3), ("station", "true_contact_centroid_W", 3),
    ("station", "true_process_force_W", 3), ("station", "true_process_torque_W", 3),
    ("station", "true_process_power_W", 1),
    ("station", "true_disc_position_W", 3), ("station", "true_disc_velocity_W", 3),
    ("station", "true_tool_axis_W", 3),
    ("station", "true_tool_x_W", 3),
    ("station", "joint_position_measured", 7),
    ("controller", "safety_status", 6), ("controller", "joint_torque_command", 7),
    ("controller", "joint_position_command", 7),
)
# Logged too when D_wall comes from the camera (distance="camera").
CAMERA_LOGGED = (("controller", "marker_lost_frames", 1), ("controller", "distance_valid", 1))


def LoggedSignals(distance: str = "geometric") -> tuple:
    """The (subsystem, port, size) rows a closed loop with that distance source logs."""
    return LOGGED + CAMERA_LOGGED if distance == "camera" else LOGGED


@dataclass
class ClosedLoop:
    """The closed-loop diagram and what a run needs to find in it."""

    diagram: Diagram
    station: Diagram
    controller: Diagram
    logger: object
    path: object
    logged: tuple = LOGGED



def AddSignalLogger(builder: DiagramBuilder, systems: dict, logged: tuple, rate_hz: float,
                    sampled: tuple = ()):
    """Logs the ``logged`` (subsystem, port, size) signals, muxed, at ``rate_hz``.

    ``systems`` maps the subsystem names of ``logged`` to the systems. The
    rows named in ``sampled`` ((subsystem, port) pairs: the controller's
    outputs computed from its inputs at the tick) go through one C++
    ZeroOrderHold that samples them at each tick, with the tick's own
    calculation, so the log shows what the tick computed and the logger
    makes no block compute anything again (a logger publishes before the
    tick's updates, when those outputs would otherwise be computed once more
    from the previous tick's state). The ZeroOrderHold's sample of tick k
    is logged at tick k + 1, with the station's outputs of that time: both
    come from the plant's state after its step at tick k. The first row (t
    = 0) has no sample: read the log with :func:`ReadLog`.
    """
    period = 1.0 / rate_hz
    sampled = [(system, port) for system, port, _ in logged if (system, port) in set(sampled)]
    ports = {}
    if sampled:
        joined = AddConcatenation(
            builder, [systems[system].GetOutputPort(port) for system, port in sampled],
            "log_sampled_inputs")
        hold = builder.AddNamedSystem("log_sample", ZeroOrderHold(period, joined.size()))
        builder.Connect(joined, hold.get_input_port())
        slices = AddSelectors(builder, hold.get_output_port(), tuple(
            (f"{system}/{port}", systems[system].GetOutputPort(port).size())
            for system, port in sampled), name="log_sampled")
        ports = {(system, port): slices[f"{system}/{port}"] for system, port in sampled}
    mux = builder.AddNamedSystem("log_mux", Multiplexer([size for _, _, size in logged]))
    for i, (system, port, _) in enumerate(logged):
        source = ports.get((system, port)) or systems[system].GetOutputPort(port)
        builder.Connect(source, mux.get_input_port(i))
    return LogVectorOutput(mux.get_output_port(), builder, period)


def FeedthroughRows(controller: Diagram, logged: tuple) -> tuple:
    """The (subsystem, port) of the controller's logged outputs computed from its inputs."""
    return tuple(("controller", port) for system, port, _ in logged
                 if system == "controller"
                 and controller.HasDirectFeedthrough(controller.GetOutputPort(port).get_index()))


def ReadLog(logger, context, logged: tuple = LOGGED, spool=None, mmap: bool = False
            ) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The logged signals by port name, and their times, from the first tick's sample on.

    Drops the first row (t = 0): it holds no sample of the tick
    (``AddSignalLogger``). With a ``spool``
    (``grinding.hardware.signal_spool.SignalSpool`` of this logger), the log
    is its file's, drained first (``mmap``: read-only views of the file).
    """
    if spool is None:
        data = logger.FindLog(context)
        values, times = data.data(), data.sample_times()
    else:
        spool.Drain(context)
        values, times = spool.Load(mmap)
    return UnpackLog(values[:, 1:], logged), times[1:]


def _ConnectThrough(builder: DiagramBuilder, source, sink, names, layer=None) -> None:
    """Connects the ports ``names`` of ``source`` to those of ``sink``, through
    ``layer`` (a system with the same port names in and out) if given."""
    for name in names:
        if layer is None:
            builder.Connect(source.GetOutputPort(name), sink.GetInputPort(name))
        else:
            builder.Connect(source.GetOutputPort(name), layer.GetInputPort(name))
            builder.Connect(layer.GetOutputPort(name), sink.GetInputPort(name))



def BuildClosedLoop(scenario: Scenario, *, meshcat: Meshcat | None = None,
                    controller: str = "smooth", distance: str = "geometric",
                    faults=(), force_law=None, runtime_inputs: bool = False) -> ClosedLoop:
    """The station and the controller, connected port by port, plus a logger.

    The closed loop by hand, in order::

        scenario = LoadScenario(name="Short")
        loop = BuildClosedLoop(scenario)
        simulator = Simulator(loop.diagram)
        context = simulator.get_mutable_context()
        InitializeContext(loop.diagram, context, scenario)  # the seed, the locked joint
        simulator.AdvanceTo(loop.path.duration)

    (``RunScenario`` does this, with a ``RunMonitor``, and writes the run's
    files.) Without ``InitializeContext`` the run still simulates, with
    other noise than ``grinding-sim``'s. The contact force is logged three ways (``LOGGED``):
    the station's ``true_contact_force_W`` (the wall's force on the disc in
    W, simulation truth), the controller's ``F_normal`` (the F/T sensor's
    normal force, raw) and ``F_filtered`` (its moving average, Eq. 7).

    ``controller`` names the controller diagram (``grinding.diagrams.controller.CONTROLLERS``:
    "smooth", the paper's, or a baseline). ``distance`` is the source of D_wall
    (``grinding.diagrams.smooth_controller.DISTANCE_SOURCES``); "camera" (smooth controller
    only) wires the station's ``camera_rgb`` to the controller, and needs
    ``camera.enabled``. ``faults`` (grinding.cell.faults.Fault, checked with
    CheckFaults) adds the fault layers: the cell's in the station,
    MeasurementFaults and ImageFault between the station and the controller,
    CommandDelay between the controller and the station, and the controller
    built from ControllerScenario (what a wrong calibration makes it believe).
    ``force_law`` and ``runtime_inputs`` go to ``MakeController`` (the smooth
    controller only); with ``runtime_inputs`` the closed loop exports the
    controller's optional inputs ``F_final`` and ``speed_scale`` as its own
    (unconnected: the scenario's values).

    After building, call ``grinding.diagrams.station.InitializeContext`` once
    on the root context (``loop.diagram``), before the Simulator's Initialize
    (the module docstring shows the whole loop).
    """
    if distance == "camera":
        if not scenario.camera.enabled:
            raise ScenarioError("scenario field 'camera.enabled': the camera distance needs "
                                "the camera (camera.enabled: true)")
    faults = tuple(faults)
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeGrindingStation(scenario, meshcat, faults))
    believed = ControllerScenario(scenario, faults)
    model = ArmModel(believed)  # the controller's one arm model
    path = MakePath(scenario, model)
    controller = builder.AddNamedSystem("controller", MakeController(
        believed, controller=controller, path=path, distance=distance, model=model,
        force_law=force_law, runtime_inputs=runtime_inputs))
    if runtime_inputs:
        for name in RUNTIME_INPUTS:
            builder.ExportInput(controller.GetInputPort(name), name)
    if distance == "camera":
        image = station.GetOutputPort("camera_rgb")
        lost = next((f for f in faults if f.layer == "image"), None)
        if lost is not None:
            layer = builder.AddNamedSystem("image_fault", ImageFault(
                lost, scenario.camera.width, scenario.camera.height))
            builder.Connect(image, layer.get_input_port())
            image = layer.get_output_port()
        builder.Connect(image, controller.GetInputPort("camera_rgb"))
    delay = next((f for f in faults if f.layer == "command"), None)
    command_layer = (None if delay is None else builder.AddNamedSystem(
        "command_fault", CommandDelay(delay, scenario.control.rate_hz)))
    measurement_layer = (builder.AddNamedSystem("measurement_fault", MeasurementFaults(
        faults, scenario.ft_sensor.rate_hz)) if any(f.layer == "measurement" for f in faults)
        else None)
    _ConnectThrough(builder, controller, station, COMMANDS, command_layer)
    _ConnectThrough(builder, station, controller, MEASUREMENTS, measurement_layer)
    logged = LoggedSignals(distance)
    logger = AddSignalLogger(builder, {"station": station, "controller": controller}, logged,
                             scenario.control.rate_hz, FeedthroughRows(controller, logged))
    diagram = builder.Build()
    diagram.set_name("grinding_closed_loop")
    return ClosedLoop(diagram, station, controller, logger, path, logged)



_LATCHED = float(Mode.RETRACT)  # the modes the safety stop ends a run after
_NOTHING = EventStatus.DidNothing()  # a monitor's usual answer (immutable, made once)


class RunMonitor:
    """A Simulator monitor that ends a run and reports its progress, from one place.

    Called after every step (``simulator.set_monitor(monitor)``): with
    ``progress``, every ``progress_every_s`` of simulated time it reports on
    ``stream``, as a progress bar redrawn in place (``\\r``) if the stream is
    a terminal, else as one line per finished phase of the path (the
    approach, each stroke: the controller's ``segment``) and one at the end,
    so a log file gets a few lines, not a bar per step. Once the controller's
    supervisor has tripped into hold or retract (``safety.enabled``), it ends
    the run ``safety.stop_after_s`` after the trip (the safe state is
    recorded, then the run stops; a supervisor that only records lets it go
    on). One
    ``simulator.AdvanceTo(end_s)`` then runs the whole run; the simulator
    stops at ``end_s`` or at that stop, whichever comes first.

    Args:
        controller: The controller diagram (its ``safety_status`` port).
        root_context: The root context of the diagram holding it.
        scenario: The scenario (``safety``).
        end_s: The run's end [s] (for the progress bar).
        progress: Report the progress.
        stream: Where to (default: sys.stderr when reporting).
        label: The bar's prefix.

    Attributes:
        stopped_by_safety: Whether the safety stop ended the run.
        wall_s: Wall time from the first call to the last [s].
    """

    def __init__(self, controller: Diagram, root_context, scenario: Scenario, end_s: float,
                 progress: bool = True, stream=None, label: str = "",
                 progress_every_s: float = 0.25):
        self._status = controller.GetOutputPort("safety_status")
        self._segment = (controller.GetOutputPort("segment")
                         if controller.HasOutputPort("segment") else None)
        self._context = controller.GetMyContextFromRoot(root_context)
        self._act = scenario.safety.enabled
        self._stop_after = scenario.safety.stop_after_s
        self._end = end_s
        self._progress = progress
        self._stream = stream
        self._label = label
        self._bar = progress and _IsTerminal(stream or sys.stderr)
        self._phase = 0  # the path's segment reported last (lines, off a terminal)
        self._phase_start = 0.0
        self._every = progress_every_s
        self._next = 0.0
        self._last_t: float | None = None
        self._start: float | None = None
        self.stopped_by_safety = False
        self.wall_s = 0.0

    def __call__(self, context) -> EventStatus:
        t = context.get_time()
        now = time.perf_counter()
        if self._start is None:
            self._start = now
        self.wall_s = now - self._start
        self._last_t = t
        if self._progress and t >= self._next:
            self._next = t + self._every
            self._Report(t)
        if self._act:
            # As Python floats: a numpy float against an IntEnum costs microseconds.
            mode, _, trip_time = self._status.Eval(self._context).tolist()[:3]
            if mode >= _LATCHED and t >= trip_time + self._stop_after - 1e-9:
                self.stopped_by_safety = True
                if self._bar:
                    self._Print(t)
                return EventStatus.ReachedTermination(
                    None, f"safety stop {self._stop_after:g} s after the trip at {trip_time:g} s")
        return _NOTHING

    def Finish(self) -> None:
        """Reports the run's end: the bar, or the end's line (call after the run)."""
        stream = self._stream or sys.stderr
        if self._bar:
            if self._last_t is not None:
                self._Print(self._last_t)
            print(file=stream)
        elif self._progress:
            t = self._last_t if self._last_t is not None else 0.0
            with contextlib.suppress(Exception):  # a phase that ended since the last report
                self._Report(t)
            rate = t / self.wall_s if self.wall_s > 0 else 0.0
            how = (f"the safety stop {self._stop_after:g} s after a trip"
                   if self.stopped_by_safety else "its end")
            during = f" in {_PhaseName(self._phase)}" if self._segment is not None else ""
            print(f"{self._label}ended at {t:.2f}/{self._end:.2f} s sim{during} ({how}), "
                  f"{rate:.2f}x real time", file=stream, flush=True)

    def _Report(self, t: float) -> None:
        if self._bar:
            self._Print(t)
            return
        if self._segment is None:
            return
        segment = int(self._segment.Eval(self._context)[0])
        if segment != self._phase:
            print(f"{self._label}{self._phase_start:.2f}-{t:.2f} s sim: "
                  f"{_PhaseName(self._phase)} done", file=self._stream or sys.stderr, flush=True)
            self._phase, self._phase_start = segment, t

    def _Print(self, t: float) -> None:
        width, end = 30, self._end
        done = min(width, int(width * t / end)) if end > 0 and math.isfinite(end) else width
        bar = "#" * done + "-" * (width - done)
        rate = t / self.wall_s if self.wall_s > 0 else 0.0
        print(f"\r{self._label}[{bar}] {t:6.2f}/{end:.2f} s sim, {rate:4.2f}x real time",
              end="", file=self._stream or sys.stderr, flush=True)


def _PhaseName(segment: int) -> str:
    """The path's segment k (grinding.control.trajectory.PathTrajectory) in words."""
    if segment == 0:
        return "the approach"
    return f"stroke {segment} (waypoint {segment - 1} to {segment})"


def _IsTerminal(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


def UnpackLog(data: np.ndarray, logged: tuple = LOGGED) -> dict[str, np.ndarray]:
    """The rows of a logger's data (``logged``'s order) by port name (time along axis 0)."""
    out, row = {}, 0
    for _, port, size in logged:
        out[port] = data[row:row + size].T if size > 1 else data[row]
        row += size
    return out
