"""The main job: the controller closed around the simulated cell, run and recorded.

``BuildClosedLoop`` wires the controller to the station through the station's
exported ports only (the same names the hardware interface exports).
``RunScenario`` simulates it, then writes ``metrics.json``, ``log.npz``, the
figures and ``replay.html`` into the output folder: in every case, a safety
trip (the run then stops ``safety.stop_after_s`` after a trip into hold or
retract), a simulation that fails, or an interrupt (outputs written, then the
KeyboardInterrupt goes on). Faults (grinding.faults) are injected where they
would happen: in the cell, between the station and the controller, in the
controller's model, between the controller and the station.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Multiplexer

from diagrams.baselines import MakeNamedController
from diagrams.controller import MakeController, MakePath, SeedController, WristToDiscFace
from diagrams.station import InitializeStationContext, MakeGrindingStation
from grinding.camera_calibration import CameraCalibrationFor, WriteCalibration
from grinding.cell_model import WallFacePose
from grinding.faults import (
    CommandDelay,
    ControllerScenario,
    ImageFault,
    MeasurementFaults,
)
from grinding.force_sensing import DiscWallDistance
from grinding.metrics import ComputeMetrics, SafetyMetrics, WriteStrictJson
from grinding.safety import Mode
from grinding.scenario import Scenario, ScenarioError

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
    ("station", "true_contact_centroid_W", 3), ("station", "true_process_force_W", 3),
    ("station", "true_disc_position_W", 3), ("station", "true_tool_axis_W", 3),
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


def BuildClosedLoop(scenario: Scenario, meshcat: Meshcat | None = None,
                    controller: str = "smooth", distance: str = "geometric",
                    faults=()) -> ClosedLoop:
    """The station and the controller, connected port by port, plus a logger.

    ``controller`` names the controller diagram (``diagrams.baselines.CONTROLLERS``:
    "smooth", the paper's, or a baseline). ``distance`` is the source of D_wall
    (``diagrams.controller.DISTANCE_SOURCES``); "camera" (smooth controller
    only) wires the station's ``camera_rgb`` to the controller, and needs
    ``camera.enabled``. ``faults`` (grinding.faults.Fault, checked with
    CheckFaults) adds the fault layers: the cell's in the station,
    MeasurementFaults and ImageFault between the station and the controller,
    CommandDelay between the controller and the station, and the controller
    built from ControllerScenario (what a wrong calibration makes it believe).
    """
    if distance == "camera":
        if controller != "smooth":
            raise ScenarioError(f"the camera distance drives the smooth controller only, "
                                f"not '{controller}'")
        if not scenario.camera.enabled:
            raise ScenarioError("scenario field 'camera.enabled': the camera distance needs "
                                "the camera (camera.enabled: true)")
    faults = tuple(faults)
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeGrindingStation(scenario, meshcat, faults))
    path = MakePath(scenario)
    believed = ControllerScenario(scenario, faults)
    if distance == "camera":
        controller = builder.AddNamedSystem(
            "controller", MakeController(believed, path, distance=distance))
        image = station.GetOutputPort("camera_rgb")
        lost = next((f for f in faults if f.layer == "image"), None)
        if lost is not None:
            layer = builder.AddNamedSystem("image_fault", ImageFault(
                lost, scenario.camera.width, scenario.camera.height))
            builder.Connect(image, layer.get_input_port())
            image = layer.get_output_port()
        builder.Connect(image, controller.GetInputPort("camera_rgb"))
    else:
        controller = builder.AddNamedSystem(
            "controller", MakeNamedController(controller, believed, path))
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


def _Unpack(data: np.ndarray, logged: tuple = LOGGED) -> dict[str, np.ndarray]:
    out, row = {}, 0
    for _, port, size in logged:
        out[port] = data[row:row + size].T if size > 1 else data[row]
        row += size
    return out


def MakeLog(raw: dict[str, np.ndarray], t: np.ndarray, scenario: Scenario) -> dict:
    """The documented log (``grinding.figures.LOG_KEYS``) from the logged signals."""
    X_WP = WallFacePose(scenario.wall)
    R_WP = X_WP.rotation().matrix()
    n_W = R_WP[:, 2]
    L = WristToDiscFace(scenario)
    r_d = raw["r_d"] - L * n_W  # the disc face's desired centre
    p = raw["true_disc_position_W"]
    F_contact_W = raw["true_contact_force_W"]
    F_contact = F_contact_W @ n_W
    # ZMP (centre of pressure of the tool-wall contact) in the tool frame T.
    axis = raw["true_tool_axis_W"]
    rel = raw["true_contact_centroid_W"] - p
    zmp = np.full((t.size, 2), np.nan)
    touching = F_contact > 0.5
    for i in np.flatnonzero(touching):
        z = axis[i] / np.linalg.norm(axis[i])
        x = np.cross([0.0, 0.0, 1.0], z)
        x = x / np.linalg.norm(x) if np.linalg.norm(x) > 1e-9 else np.array([1.0, 0, 0])
        y = np.cross(z, x)
        zmp[i] = [rel[i] @ x, rel[i] @ y]
    return {
        "t": t, "r_d": r_d, "r_d_dot": raw["r_d_dot"], "p": p, "v": raw["v_disc_W"],
        "R_WP": R_WP, "p_WP": X_WP.translation().copy(),
        "F_d": raw["F_d"], "F_filtered": raw["F_filtered"], "F_raw": raw["F_normal"],
        "F_contact": F_contact, "F_cmd": raw["F_cmd"], "S_f": raw["S_f"], "S_v": raw["S_v"],
        "ft_force_S": raw["ft_wrench_S"][:, 3:], "ft_torque_S": raw["ft_wrench_S"][:, :3],
        "tau_wrist": raw["joint_torque_measured"][:, 4:6],
        "tau_wrist_external": raw["joint_torque_external"][:, 4:6],
        "zmp_T": zmp, "disc_radius": np.array(scenario.tool.disc_diameter_m / 2),
        "D_wall": raw["D_wall"], "t_impact": raw["t_impact"], "segment": raw["segment"],
        "q": raw["joint_position_measured"], "process_force_W": raw["true_process_force_W"],
        "contact_force_W": F_contact_W,
        "D_wall_true": np.array([
            DiscWallDistance(p[i], axis[i] / np.linalg.norm(axis[i]),
                             scenario.tool.disc_diameter_m / 2, X_WP.translation(), n_W)
            if np.all(np.isfinite(axis[i])) and np.linalg.norm(axis[i]) > 0 else np.nan
            for i in range(t.size)]),
        "marker_lost_frames": raw.get("marker_lost_frames", np.zeros(t.size)),
        "distance_valid": raw.get("distance_valid", np.ones(t.size)),
        "safety_status": raw.get("safety_status", np.zeros((t.size, 6))),
        "tau_cmd": raw.get("joint_torque_command", np.zeros((t.size, 7))),
        "q_cmd": raw.get("joint_position_command", np.zeros((t.size, 7))),
    }


def RunScenario(
    scenario: Scenario,
    out_dir: Path | None = None,
    meshcat: Meshcat | None = None,
    replay: bool = True,
    figures: bool = True,
    progress: bool = True,
    duration_s: float | None = None,
    controller: str = "smooth",
    distance: str = "geometric",
    faults=(),
) -> tuple[dict, dict]:
    """Simulates the scenario and writes its outputs.

    Args:
        scenario: A validated scenario.
        out_dir: Where to write metrics.json, log.npz, figures and replay.html;
            None writes nothing.
        meshcat: A Meshcat to show the run live; one is made (on localhost)
            for the replay if ``replay`` and none is given.
        replay: Record the run and save ``replay.html``.
        figures: Write the figures.
        progress: Print a progress bar on stderr.
        duration_s: Simulated time; default the path's duration plus
            ``settle_time_s``.
        controller: The controller's name (see :func:`BuildClosedLoop`).
        distance: The source of D_wall, "geometric" or "camera" (see
            :func:`BuildClosedLoop`); a camera run also writes
            ``camera_calibration.yaml``.
        faults: Faults to inject (grinding.faults.Fault, see :func:`BuildClosedLoop`).

    Returns:
        (metrics, log).
    """
    if replay and meshcat is None and out_dir is not None:
        meshcat = Meshcat()
    loop = BuildClosedLoop(scenario, meshcat, controller, distance, faults)
    simulator = Simulator(loop.diagram)
    context = simulator.get_mutable_context()
    InitializeStationContext(loop.station, context, scenario)
    SeedController(loop.controller, context, scenario)
    end = loop.path.duration + scenario.settle_time_s if duration_s is None else duration_s
    if meshcat is not None and replay:
        meshcat.StartRecording(set_visualizations_while_recording=False)
    wall_start = time.perf_counter()
    chunk = 0.25
    t = 0.0
    failure = None
    interrupted = None
    status = loop.controller.GetOutputPort("safety_status")
    try:
        simulator.Initialize()
        while t < end - 1e-9:
            t = min(end, t + chunk)
            simulator.AdvanceTo(t)
            if progress:
                _Progress(t, end, time.perf_counter() - wall_start)
            # After a trip into hold or retract, record the safe state, then stop (a
            # supervisor that only records, safety.enabled false, lets the run go on).
            mode, _, trip_time = status.Eval(loop.controller.GetMyContextFromRoot(context))[:3]
            if scenario.safety.enabled and Mode(int(mode)) in (Mode.RETRACT, Mode.HOLD):
                end = min(end, max(t, trip_time + scenario.safety.stop_after_s))
    except KeyboardInterrupt as e:  # write what was logged, then stop
        failure, interrupted = "interrupted (KeyboardInterrupt)", e
    except Exception as e:  # noqa: BLE001 (a diverging simulation: keep what was logged)
        failure = f"{type(e).__name__}: {(str(e).strip().splitlines() or [''])[0]}"
    wall = time.perf_counter() - wall_start
    if progress:
        print(file=sys.stderr)
    sim_time = context.get_time()
    data = loop.logger.FindLog(context)
    raw = _Unpack(data.data(), loop.logged)
    try:
        log = MakeLog(raw, data.sample_times(), scenario)
        metrics = RunMetrics(log, scenario, loop.path, sim_time, wall, failure)
    except Exception as e:  # noqa: BLE001 (a log too short for the metrics: keep it raw)
        log = {"t": data.sample_times(), **raw}
        metrics = {"sim_time_s": sim_time, "wall_time_s": wall, "completed": False,
                   "failure": failure or f"metrics: {type(e).__name__}: {e}",
                   **SafetyMetrics(MakeSafetyLog(raw, data.sample_times()))}
        figures = False
    if faults:
        metrics["faults"] = [f.Describe() for f in faults]
    if out_dir is not None:
        out_dir = Path(out_dir)
        WriteRunOutputs(out_dir, metrics, log, figures)
        if distance == "camera":  # the calibration the run used, in OpenCV's format
            WriteCalibration(out_dir / "camera_calibration.yaml",
                             CameraCalibrationFor(scenario.camera))
        if meshcat is not None and replay:
            meshcat.StopRecording()
            meshcat.PublishRecording()
            (out_dir / "replay.html").write_text(meshcat.StaticHtml())
    if interrupted is not None:
        raise interrupted
    return metrics, log


def MakeSafetyLog(raw: dict, t: np.ndarray) -> dict:
    """The log entries SafetyMetrics reads, from the logged signals."""
    return {"t": t, "safety_status": raw.get("safety_status", np.zeros((t.size, 6))),
            "tau_cmd": raw.get("joint_torque_command", np.zeros((t.size, 7))),
            "q_cmd": raw.get("joint_position_command", np.zeros((t.size, 7)))}


def RunMetrics(log: dict, scenario: Scenario, path, sim_time: float, wall: float,
               failure: str | None) -> dict:
    """The metrics of a run's log, with its timing and completion."""
    seg_times = path.segment_start_times
    grinding_start = seg_times[1] if len(seg_times) > 1 else path.duration
    metrics = ComputeMetrics(log, scenario.task.ramp_time_s, grinding_start,
                             path.duration, scenario.transition.D_initial_m)
    finite = all(np.all(np.isfinite(log[k])) for k in ("q", "F_cmd", "p"))
    metrics.update(SafetyMetrics(log))
    metrics.update({
        "sim_time_s": sim_time, "wall_time_s": wall,
        "realtime_factor": sim_time / wall if wall > 0 else math.nan,
        "completed": bool(failure is None and finite and sim_time >= path.duration
                          and not metrics["contact_lost_in_grinding"]
                          and (metrics["safety_stop"] is None or not scenario.safety.enabled)),
        "failure": failure,
    })
    return metrics


def WriteRunOutputs(out_dir: Path, metrics: dict, log: dict, figures: bool = True) -> None:
    """Writes log.npz, metrics.json (strict JSON: NaN as null) and the figures."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out_dir / "log.npz", **log)
    WriteStrictJson(out_dir / "metrics.json", metrics)  # NaN and inf as null
    if figures:
        from grinding.figures import MakeFigures

        try:
            MakeFigures(log, metrics, out_dir)
        except Exception as e:  # noqa: BLE001 (the log and the metrics are on disk)
            metrics["figures_failure"] = f"{type(e).__name__}: {e}"
            WriteStrictJson(out_dir / "metrics.json", metrics)


def _Progress(t: float, end: float, wall: float) -> None:
    width = 30
    done = int(width * t / end) if end > 0 else width
    bar = "#" * done + "-" * (width - done)
    rate = t / wall if wall > 0 else 0.0
    print(f"\r[{bar}] {t:6.2f}/{end:.2f} s sim, {rate:4.2f}x real time", end="",
          file=sys.stderr, flush=True)
