"""The main job: the controller closed around the simulated cell, run and recorded.

``BuildClosedLoop`` wires the controller to the station through the station's
exported ports only (the same names the hardware interface exports).
``RunScenario`` simulates it, then writes ``metrics.json``, ``log.npz``, the
figures and ``replay.html`` into the output folder.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Multiplexer

from diagrams.controller import MakeController, MakePath, WristToDiscFace
from diagrams.station import InitializeStationContext, MakeGrindingStation
from grinding.cell_model import WallFacePose
from grinding.metrics import ComputeMetrics
from grinding.scenario import Scenario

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
)


@dataclass
class ClosedLoop:
    """The closed-loop diagram and what a run needs to find in it."""

    diagram: Diagram
    station: Diagram
    controller: Diagram
    logger: object
    path: object


def BuildClosedLoop(scenario: Scenario, meshcat: Meshcat | None = None) -> ClosedLoop:
    """The station and the controller, connected port by port, plus a logger."""
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeGrindingStation(scenario, meshcat))
    path = MakePath(scenario)
    controller = builder.AddNamedSystem("controller", MakeController(scenario, path))
    for name in COMMANDS:
        builder.Connect(controller.GetOutputPort(name), station.GetInputPort(name))
    for name in MEASUREMENTS:
        builder.Connect(station.GetOutputPort(name), controller.GetInputPort(name))
    systems = {"station": station, "controller": controller}
    mux = builder.AddNamedSystem("log_mux", Multiplexer([size for _, _, size in LOGGED]))
    for i, (system, port, _) in enumerate(LOGGED):
        builder.Connect(systems[system].GetOutputPort(port), mux.get_input_port(i))
    logger = LogVectorOutput(mux.get_output_port(), builder, 1.0 / scenario.control.rate_hz)
    diagram = builder.Build()
    diagram.set_name("grinding_closed_loop")
    return ClosedLoop(diagram, station, controller, logger, path)


def _Unpack(data: np.ndarray) -> dict[str, np.ndarray]:
    out, row = {}, 0
    for _, port, size in LOGGED:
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
    }


def RunScenario(
    scenario: Scenario,
    out_dir: Path | None = None,
    meshcat: Meshcat | None = None,
    replay: bool = True,
    figures: bool = True,
    progress: bool = True,
    duration_s: float | None = None,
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

    Returns:
        (metrics, log).
    """
    if replay and meshcat is None and out_dir is not None:
        meshcat = Meshcat()
    loop = BuildClosedLoop(scenario, meshcat)
    simulator = Simulator(loop.diagram)
    context = simulator.get_mutable_context()
    InitializeStationContext(loop.station, context, scenario)
    noise = loop.controller.GetSubsystemByName("distance_noise")
    noise.SetRandomContext(noise.GetMyMutableContextFromRoot(context),
                           RandomGenerator(scenario.ft_sensor.seed + 1))
    end = loop.path.duration + scenario.settle_time_s if duration_s is None else duration_s
    if meshcat is not None and replay:
        meshcat.StartRecording(set_visualizations_while_recording=False)
    simulator.Initialize()
    wall_start = time.perf_counter()
    chunk = 0.25
    t = 0.0
    failure = None
    try:
        while t < end - 1e-9:
            t = min(end, t + chunk)
            simulator.AdvanceTo(t)
            if progress:
                _Progress(t, end, time.perf_counter() - wall_start)
    except RuntimeError as e:  # a diverging simulation: keep what was logged
        failure = str(e).splitlines()[0]
    wall = time.perf_counter() - wall_start
    if progress:
        print(file=sys.stderr)
    sim_time = context.get_time()
    data = loop.logger.FindLog(context)
    raw = _Unpack(data.data())
    log = MakeLog(raw, data.sample_times(), scenario)
    seg_times = loop.path.segment_start_times
    grinding_start = seg_times[1] if len(seg_times) > 1 else loop.path.duration
    metrics = ComputeMetrics(log, scenario.task.ramp_time_s, grinding_start,
                             loop.path.duration, scenario.transition.D_initial_m)
    finite = all(np.all(np.isfinite(log[k])) for k in ("q", "F_cmd", "p"))
    metrics.update({
        "sim_time_s": sim_time, "wall_time_s": wall,
        "realtime_factor": sim_time / wall if wall > 0 else math.nan,
        "completed": bool(failure is None and finite and sim_time >= loop.path.duration
                          and not metrics["contact_lost_in_grinding"]),
        "failure": failure,
    })
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(out_dir / "log.npz", **log)
        # Strict JSON: what did not happen (NaN) is null.
        strict = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                  for k, v in metrics.items()}
        (out_dir / "metrics.json").write_text(json.dumps(strict, indent=2, allow_nan=False))
        if figures:
            from grinding.figures import MakeFigures

            MakeFigures(log, metrics, out_dir)
        if meshcat is not None and replay:
            meshcat.StopRecording()
            meshcat.PublishRecording()
            (out_dir / "replay.html").write_text(meshcat.StaticHtml())
    return metrics, log


def _Progress(t: float, end: float, wall: float) -> None:
    width = 30
    done = int(width * t / end) if end > 0 else width
    bar = "#" * done + "-" * (width - done)
    rate = t / wall if wall > 0 else 0.0
    print(f"\r[{bar}] {t:6.2f}/{end:.2f} s sim, {rate:4.2f}x real time", end="",
          file=sys.stderr, flush=True)
