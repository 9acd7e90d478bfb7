"""The closed loop: the controller wired to the station through its ports, plus a logger.

``BuildClosedLoop`` connects the controller to the station through the
station's exported ports only (the same names the hardware interface
exports), with the fault layers of ``grinding.cell.faults`` in between when
asked, and logs ``LOGGED`` at the control rate. ``grinding.evaluation.run``
runs it and writes its outputs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Multiplexer

from grinding.cell.faults import (
    CommandDelay,
    ControllerScenario,
    ImageFault,
    MeasurementFaults,
)
from grinding.config import Scenario, ScenarioError
from grinding.control.trajectory import MakePath
from grinding.diagrams.controller import MakeController
from grinding.diagrams.station import MakeGrindingStation

COMMANDS = ("joint_position_command", "joint_torque_command", "joint_stiffness",
            "joint_damping")
MEASUREMENTS = ("joint_position_measured", "joint_velocity_estimated", "ft_wrench_S")

# What is logged, at the control rate: (subsystem, port, size).
LOGGED = (
    ("controller", "r_d", 3), ("controller", "r_d_dot", 3), ("controller", "segment", 1),
    ("controller", "p_disc_W", 3), ("controller", "v_disc_W", 3),
    ("controller", "D_wall", 1), ("controller", "S_f", 1), ("controller", "S_v", 1),
    ("controller", "t_impact", 1), ("controller", "F_normal", 1),
    ("controller", "F_filtered", 1), ("controller", "F_d", 1), ("controller", "F_cmd", 1),
    ("station", "ft_wrench_S", 6), ("station", "joint_torque_measured", 7),
    ("station", "joint_torque_external", 7), ("station", "true_contact_force_W", 3),
    ("station", "true_contact_moment_W", 3), ("station", "true_contact_centroid_W", 3),
    ("station", "true_process_force_W", 3), ("station", "true_process_torque_W", 3),
    ("station", "true_process_power_W", 1),
    ("station", "true_disc_position_W", 3), ("station", "true_tool_axis_W", 3),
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

@dataclass
class ClosedLoop:
    """The closed-loop diagram and what a run needs to find in it."""

    diagram: Diagram
    station: Diagram
    controller: Diagram
    logger: object
    path: object
    logged: tuple = LOGGED



def AddSignalLogger(builder: DiagramBuilder, systems: dict, logged: tuple, rate_hz: float):
    """Logs the ``logged`` (subsystem, port, size) signals, muxed, at ``rate_hz``.

    ``systems`` maps the subsystem names of ``logged`` to the systems.
    """
    mux = builder.AddNamedSystem("log_mux", Multiplexer([size for _, _, size in logged]))
    for i, (system, port, _) in enumerate(logged):
        builder.Connect(systems[system].GetOutputPort(port), mux.get_input_port(i))
    return LogVectorOutput(mux.get_output_port(), builder, 1.0 / rate_hz)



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
                    faults=()) -> ClosedLoop:
    """The station and the controller, connected port by port, plus a logger.

    The closed loop by hand, in order::

        scenario = LoadScenario(name="Short")
        loop = BuildClosedLoop(scenario)
        simulator = Simulator(loop.diagram)
        context = simulator.get_mutable_context()
        InitializeStationContext(loop.station, context, scenario)  # F/T noise seed, weld
        SeedController(loop.controller, context, scenario)  # the distance noise seed
        simulator.AdvanceTo(loop.path.duration)

    (``RunScenario`` does this, and writes the run's files.) Without the two
    seeding calls the run still simulates, with other noise than
    ``grinding-sim``'s. The contact force is logged three ways (``LOGGED``):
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
    """
    if distance == "camera":
        if not scenario.camera.enabled:
            raise ScenarioError("scenario field 'camera.enabled': the camera distance needs "
                                "the camera (camera.enabled: true)")
    faults = tuple(faults)
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeGrindingStation(scenario, meshcat, faults))
    path = MakePath(scenario)
    believed = ControllerScenario(scenario, faults)
    controller = builder.AddNamedSystem("controller", MakeController(
        believed, controller=controller, path=path, distance=distance))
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
                             scenario.control.rate_hz)
    diagram = builder.Build()
    diagram.set_name("grinding_closed_loop")
    return ClosedLoop(diagram, station, controller, logger, path, logged)



def UnpackLog(data: np.ndarray, logged: tuple = LOGGED) -> dict[str, np.ndarray]:
    out, row = {}, 0
    for _, port, size in logged:
        out[port] = data[row:row + size].T if size > 1 else data[row]
        row += size
    return out
