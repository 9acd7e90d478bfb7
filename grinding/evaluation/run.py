"""The main job: the closed loop run, its log, metrics, figures and replay written.

``RunScenario`` simulates ``grinding.diagrams.closed_loop.BuildClosedLoop``
and writes ``metrics.json``, ``log.npz``, the figures and ``replay.html``
into the output folder in every case: a safety trip (the run then stops
``safety.stop_after_s`` after a trip into hold or retract), a simulation that
fails, or an interrupt (outputs written, then the KeyboardInterrupt goes on).
Faults (grinding.cell.faults) are injected where they would happen: in the
cell, between the station and the controller, in the controller's model,
between the controller and the station.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator

from grinding.config import Scenario
from grinding.diagrams.closed_loop import BuildClosedLoop, ReadLog, RunMonitor
from grinding.diagrams.station import InitializeContext
from grinding.evaluation.metrics import ComputeMetrics, SafetyMetrics, WriteStrictJson
from grinding.model.cell_model import DiscWallDistance, WallFacePose, WristToDiscFace
from grinding.perception.camera_calibration import CameraCalibrationFor, WriteCalibration


def MakeLog(raw: dict[str, np.ndarray], t: np.ndarray, scenario: Scenario) -> dict:
    """The documented log (``grinding.evaluation.figures.LOG_KEYS``) from the logged signals."""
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
    *,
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
        faults: Faults to inject (grinding.cell.faults.Fault, see :func:`BuildClosedLoop`).

    Returns:
        (metrics, log).
    """
    if replay and meshcat is None and out_dir is not None:
        meshcat = Meshcat()
    loop = BuildClosedLoop(scenario, meshcat=meshcat, controller=controller,
                           distance=distance, faults=faults)
    simulator = Simulator(loop.diagram)
    context = simulator.get_mutable_context()
    InitializeContext(loop.diagram, context, scenario)
    end = loop.path.duration + scenario.settle_time_s if duration_s is None else duration_s
    # The monitor reports the progress and ends the run after a trip into hold
    # or retract (the safe state recorded); one AdvanceTo runs it all.
    monitor = RunMonitor(loop.controller, context, scenario, end, progress=progress)
    simulator.set_monitor(monitor)
    if meshcat is not None and replay:
        meshcat.StartRecording(set_visualizations_while_recording=False)
    wall_start = time.perf_counter()
    failure = None
    interrupted = None
    try:
        simulator.Initialize()
        simulator.AdvanceTo(end)
    except KeyboardInterrupt as e:  # write what was logged, then stop
        failure, interrupted = "interrupted (KeyboardInterrupt)", e
    except Exception as e:  # noqa: BLE001 (a diverging simulation: keep what was logged)
        failure = f"{type(e).__name__}: {(str(e).strip().splitlines() or [''])[0]}"
    wall = time.perf_counter() - wall_start
    monitor.Finish()
    sim_time = context.get_time()
    raw, times = ReadLog(loop.logger, context, loop.logged)
    try:
        log = MakeLog(raw, times, scenario)
        metrics = RunMetrics(log, scenario, loop.path, sim_time, wall, failure)
    except Exception as e:  # noqa: BLE001 (a log too short for the metrics: keep it raw)
        log = {"t": times, **raw}
        metrics = {"sim_time_s": sim_time, "wall_time_s": wall, "completed": False,
                   "failure": failure or f"metrics: {type(e).__name__}: {e}",
                   **SafetyMetrics(MakeSafetyLog(raw, times))}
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
        from grinding.evaluation.figures import MakeFigures

        try:
            MakeFigures(log, metrics, out_dir)
        except Exception as e:  # noqa: BLE001 (the log and the metrics are on disk)
            metrics["figures_failure"] = f"{type(e).__name__}: {e}"
            WriteStrictJson(out_dir / "metrics.json", metrics)
