"""The main job: the closed loop run, its log, metrics, figures and replay written.

``RunScenario`` simulates ``grinding.diagrams.closed_loop.BuildClosedLoop``
and writes ``scenario.yaml`` (first), ``metrics.json``, ``log.npz``, the
figures and ``replay.html`` into the output folder in every case: a safety
trip (the run then stops ``safety.stop_after_s`` after a trip into hold or
retract), a simulation that fails, or an interrupt, Ctrl-C or SIGTERM
(outputs written, then the KeyboardInterrupt goes on). A run that does not
complete says why in ``metrics.json``: ``safety_stop`` or ``failure``
(:func:`IncompleteReason`); ``ended`` says how it ended (:data:`ENDINGS`).

The folder is the run's alone (grinding.config.outputs): held for the run,
refused if it holds an earlier run's files (grinding.evaluation.folders.RUN_OUTPUTS) unless
``overwrite``, and every file written atomically, so a run cut short at any
moment (a second Ctrl-C while it writes, SIGKILL) leaves each file whole or
absent. Faults (grinding.cell.faults) are injected where they would happen:
in the cell, between the station and the controller, in the controller's
model, between the controller and the station.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator

from grinding.config import PathWaypoints, Scenario, TouchForce, WriteScenario
from grinding.config.interrupts import SignalName
from grinding.config.outputs import AtomicPath, HeldFolder, MoveInto, TemporaryFolder
from grinding.diagrams.closed_loop import BuildClosedLoop, ReadLog, RunMonitor
from grinding.diagrams.meshcat_view import LocalMeshcat, SaveReplay, StartReplayRecording
from grinding.diagrams.station import InitializeContext
from grinding.evaluation.folders import RUN_OUTPUTS
from grinding.evaluation.metrics import (
    CONTACT_THRESHOLD_N,
    CentreOfPressure,
    ComputeMetrics,
    FtZeroMomentPoint,
    SafetyMetrics,
    WriteStrictJson,
)
from grinding.evaluation.removal_map import RemovalLog, RemovalMetrics
from grinding.model.cell_model import (
    DiscWallDistance,
    MakeArmModel,
    RealWallPose,
    ToolSpatialInertia,
    WallFacePose,
    WristToDiscFace,
)
from grinding.perception.camera_calibration import CameraCalibrationFor, WriteCalibration

# metrics.json's ``ended``: the run reached its end (the path's, --duration's,
# or safety.stop_after_s after a trip), was interrupted (Ctrl-C), terminated
# (SIGTERM), or its simulation raised (``failure`` says what).
ENDINGS = ("end", "SIGINT", "SIGTERM", "error")


def ToolOrientations(scenario: Scenario, q: np.ndarray) -> np.ndarray:
    """R_WS, the F/T sensor's orientation, at each logged joint position (N, 7) -> (N, 3, 3).

    From the arm model's kinematics (the controller's own), so a measured log
    without ground truth has it too.
    """
    plant, handles = MakeArmModel(scenario)
    context = plant.CreateDefaultContext()
    world = plant.world_frame()
    out = np.full((len(q), 3, 3), np.nan)
    for i, qi in enumerate(np.asarray(q, float)):
        if np.all(np.isfinite(qi)):
            plant.SetPositions(context, qi)
            out[i] = plant.CalcRelativeTransform(
                context, world, handles.sensor_frame).rotation().matrix()
    return out


def MakeLog(raw: dict[str, np.ndarray], t: np.ndarray, scenario: Scenario) -> dict:
    """The documented log (``grinding.evaluation.figures.LOG_KEYS``) from the logged signals.

    Positions are in the plan's wall frame (``wall``, what the controller is
    told); the contact's normal force, its centre of pressure and the true
    D_wall are taken on the real wall (``RealWallPose``, its outward normal
    ``n_real_W``); ``v_true`` is the disc face centre's velocity in the cell
    (the measured one, ``v``, on the hardware path). ``zmp_T`` is the
    centre of pressure of the contact wrench (``CentreOfPressure``),
    ``zmp_ft_T`` the zero-moment point from the F/T wrench (``FtZeroMomentPoint``),
    both in the tool frame T. ``process_power_W`` is the drag's power; with
    ``raw["removal_depth_m"]`` (the cell's map at the run's end,
    :func:`StationRemoval`) the log holds the removal map
    (grinding.evaluation.removal_map.REMOVAL_LOG_KEYS).
    """
    X_WP = WallFacePose(scenario.wall)
    R_WP = X_WP.rotation().matrix()
    n_W = R_WP[:, 2]
    X_real = RealWallPose(scenario)
    n_real = X_real.rotation().matrix()[:, 2]
    L = WristToDiscFace(scenario)
    r_d = raw["r_d"] - L * n_W  # the disc face's desired centre
    p = raw["true_disc_position_W"]
    F_contact_W = raw["true_contact_force_W"]
    F_contact = F_contact_W @ n_real
    axis, x_axis = raw["true_tool_axis_W"], raw["true_tool_x_W"]
    cop_W = CentreOfPressure(F_contact_W, raw["true_contact_moment_W"], n_real)
    y_axis = np.cross(axis, x_axis)
    zmp = np.stack([np.einsum("ij,ij->i", cop_W, x_axis),
                    np.einsum("ij,ij->i", cop_W, y_axis)], axis=1)
    tool = scenario.tool
    inertia = ToolSpatialInertia(tool)
    zmp_ft = FtZeroMomentPoint(raw["ft_wrench_S"], ToolOrientations(
        scenario, raw["joint_position_measured"]), inertia.get_mass(), inertia.get_com(),
        tool.tool_length_m)
    removal = ({} if "removal_depth_m" not in raw else RemovalLog(
        scenario, raw["removal_depth_m"], raw.get("removal_outside_m3", 0.0), estimated=False))
    return {
        **removal, "process_power_W": raw.get("true_process_power_W", np.full(t.size, np.nan)),
        "t": t, "r_d": r_d, "r_d_dot": raw["r_d_dot"], "p": p, "v": raw["v_disc_W"],
        "v_true": raw["true_disc_velocity_W"], "n_real_W": n_real,
        "R_WP": R_WP, "p_WP": X_WP.translation().copy(),
        "F_d": raw["F_d"], "F_filtered": raw["F_filtered"], "F_raw": raw["F_normal"],
        "F_contact": F_contact, "F_cmd": raw["F_cmd"], "S_f": raw["S_f"], "S_v": raw["S_v"],
        "ft_force_S": raw["ft_wrench_S"][:, 3:], "ft_torque_S": raw["ft_wrench_S"][:, :3],
        "tau_wrist": raw["joint_torque_measured"][:, 4:6],
        "tau_wrist_external": raw["joint_torque_external"][:, 4:6],
        "zmp_T": zmp, "zmp_ft_T": zmp_ft, "disc_radius": np.array(tool.disc_diameter_m / 2),
        "D_wall": raw["D_wall"], "t_impact": raw["t_impact"],
        "t_contact": raw.get("t_contact", np.full(t.size, np.inf)), "segment": raw["segment"],
        "q": raw["joint_position_measured"], "process_force_W": raw["true_process_force_W"],
        "process_torque_W": raw["true_process_torque_W"],
        "contact_force_W": F_contact_W, "contact_moment_W": raw["true_contact_moment_W"],
        "D_wall_true": np.array([
            DiscWallDistance(p[i], axis[i] / np.linalg.norm(axis[i]),
                             tool.disc_diameter_m / 2, X_real.translation(), n_real)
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
    *,
    out_dir: Path | str | None = None,
    meshcat: Meshcat | None = None,
    replay: bool = True,
    figures: bool = True,
    progress: bool = True,
    duration_s: float | None = None,
    controller: str = "smooth",
    distance: str = "geometric",
    faults=(),
    scenario_name: str = "run",
    overwrite: bool = False,
) -> tuple[dict, dict]:
    """Simulates the scenario and writes its outputs: the whole job in one call.

    Call :func:`grinding.LoadScenario` first; nothing else is needed.
    RunScenario does, in order, what a hand-written loop must do:
    ``BuildClosedLoop``, a ``Simulator`` on its diagram,
    ``InitializeContext`` on the simulator's root context (one
    ``SetRandomContext`` from ``scenario.seed`` for every noise source, and
    the locked joint's weld: without it the run still simulates, with other
    noise than the CLI's), a ``RunMonitor`` (the progress bar, and the end
    ``safety.stop_after_s`` after a trip into hold or retract), ``Initialize``,
    one ``AdvanceTo``, then the metrics and the files.

    Args:
        scenario: A validated scenario (``LoadScenario``).
        out_dir: Where to write scenario.yaml, metrics.json, log.npz, the
            figures and replay.html; None writes nothing.
        meshcat: A Meshcat to show the run live (it is updated while the
            replay records); without one, a silent one on localhost is made
            for the replay if ``replay`` and ``out_dir``, and none otherwise.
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
        scenario_name: The name under which ``scenario.yaml`` holds the scenario.
        overwrite: If ``out_dir`` holds an earlier run's files
            (``RUN_OUTPUTS``), remove them first (else the run is refused).

    Returns:
        (metrics, log): ``metrics.json``'s content (also ``scenario_name``,
        ``controller``, ``distance`` and ``ended``), and the log (``MakeLog``).

    Raises:
        grinding.config.outputs.OutputFolderError: ``out_dir`` cannot be
            made or written, another process holds it, or it holds an
            earlier run and not ``overwrite`` (before anything is built).
        KeyboardInterrupt: After the outputs are written, if the run was
            interrupted (Ctrl-C; SIGTERM as grinding.config.interrupts.Terminated).
    """
    with HeldFolder(out_dir, RUN_OUTPUTS, existing="remove" if overwrite else "refuse") as out:
        return _RunInFolder(scenario, out, meshcat, replay, figures, progress, duration_s,
                            controller, distance, faults, scenario_name)


def _RunInFolder(scenario: Scenario, out_dir: Path | None, meshcat: Meshcat | None,
                 replay: bool, figures: bool, progress: bool, duration_s: float | None,
                 controller: str, distance: str, faults, scenario_name: str
                 ) -> tuple[dict, dict]:
    """RunScenario in a folder this process holds (or none)."""
    live = meshcat is not None
    if replay and meshcat is None and out_dir is not None:
        meshcat = LocalMeshcat()
    loop = BuildClosedLoop(scenario, meshcat=meshcat, controller=controller,
                           distance=distance, faults=faults)
    simulator = Simulator(loop.diagram)
    context = simulator.get_mutable_context()
    InitializeContext(loop.diagram, context, scenario)
    end = loop.path.duration + scenario.settle_time_s if duration_s is None else duration_s
    # The monitor reports the progress and ends the run after a trip into hold
    # or retract (the safe state recorded); one AdvanceTo runs it all.
    monitor = RunMonitor(loop.controller, context, scenario, end, progress=progress)
    wall_start = time.perf_counter()
    failure = None
    interrupted = None
    ended = "end"
    written = out_dir is None
    try:  # from the first write on, an interrupt still leaves the record
        if out_dir is not None:  # first: what the run was, whatever happens next
            WriteScenario(out_dir / "scenario.yaml", scenario, scenario_name)
            written = True
        simulator.set_monitor(monitor)
        if meshcat is not None and replay:
            StartReplayRecording(meshcat, live)
        wall_start = time.perf_counter()
        simulator.Initialize()
        simulator.AdvanceTo(end)
    except KeyboardInterrupt as e:  # write what was logged, then stop
        ended = SignalName(e)
        failure, interrupted = f"interrupted ({ended})", e
    except Exception as e:  # noqa: BLE001 (a diverging simulation: keep what was logged)
        ended = "error"
        failure = f"{type(e).__name__}: {(str(e).strip().splitlines() or [''])[0]}"
    wall = time.perf_counter() - wall_start
    monitor.Finish()
    if not written:  # the interrupt came while scenario.yaml was being written
        WriteScenario(out_dir / "scenario.yaml", scenario, scenario_name)
    sim_time = context.get_time()
    raw, times = ReadLog(loop.logger, context, loop.logged)
    raw.update(StationRemoval(loop.station, loop.station.GetMyContextFromRoot(context)))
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
    metrics.update(scenario_name=scenario_name, controller=controller, distance=distance,
                   ended=ended)
    if out_dir is not None:
        WriteRunOutputs(out_dir, metrics, log, figures)
        if distance == "camera":  # the calibration the run used, in OpenCV's format
            WriteCalibration(out_dir / "camera_calibration.yaml",
                             CameraCalibrationFor(scenario.camera))
    if meshcat is not None and replay:
        SaveReplay(meshcat, out_dir / "replay.html" if out_dir is not None else None)
    if interrupted is not None:
        raise interrupted
    return metrics, log

def StationRemoval(station, station_context) -> dict[str, np.ndarray]:
    """The simulated cell's removal map now: ``removal_depth_m`` and ``removal_outside_m3``.

    Empty if the station keeps no map (``removal.enabled`` false, or the
    LCM interface).
    """
    if not station.HasSubsystemNamed("material_removal"):
        return {}
    removal = station.GetSubsystemByName("material_removal")
    context = station.GetSubsystemContext(removal, station_context)
    return {"removal_depth_m": removal.DepthMap(context),
            "removal_outside_m3": np.array(removal.OutsideVolume(context))}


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
                             path.duration, scenario.transition.D_initial_m,
                             TouchForce(scenario))
    finite = all(np.all(np.isfinite(log[k])) for k in ("q", "F_cmd", "p"))
    metrics.update(SafetyMetrics(log))
    metrics.update(RemovalMetrics(log))
    force = scenario.task.force_N
    metrics["touchdown_peak_over_target"] = metrics["touchdown_peak_N"] / force
    metrics["contact_force_max_over_target"] = metrics["contact_force_max_N"] / force
    tripped = metrics["safety_stop"] is not None and scenario.safety.enabled
    if failure is None and not tripped:
        failure = IncompleteReason(metrics, scenario, path, sim_time, finite)
    metrics.update({
        "sim_time_s": sim_time, "wall_time_s": wall,
        "realtime_factor": sim_time / wall if wall > 0 else math.nan,
        "completed": failure is None and not tripped,
        "failure": failure,
    })
    return metrics


def IncompleteReason(metrics: dict, scenario: Scenario, path, sim_time: float,
                     finite: bool) -> str | None:
    """Why a run that neither failed nor tripped the supervisor did not complete; None if it did.

    A run completes when its log is finite, it ran to the path's end, and the
    disc stayed in contact over the whole grinding window (from t_impact +
    ``task.ramp_time_s`` to the path's end: ``ComputeMetrics``).
    """
    if not finite:
        return "non-finite joint positions, force command or disc position in the log"
    if sim_time < path.duration:
        return (f"the run ended at {sim_time:.3f} s, before the path's end at "
                f"{path.duration:.3f} s")
    if metrics["grinding_samples"] == 0:
        if not math.isfinite(metrics["impact_time_s"]):
            return "no contact: t_impact never latched (the disc did not reach the wall)"
        stroke = (" (task.waypoints_m has a single waypoint: no stroke)"
                  if len(PathWaypoints(scenario.task)) == 1 else "")
        return (f"no grinding to measure: the path ends at {metrics['grinding_end_s']:.3f} s, "
                "before the force ramp has ended (t_impact "
                f"{metrics['impact_time_s']:.3f} s + task.ramp_time_s "
                f"{scenario.task.ramp_time_s:g} s){stroke}")
    if metrics["contact_lost_in_grinding"]:
        return ("contact lost while grinding: the contact force fell to "
                f"{metrics['contact_force_min_grinding_N']:.2f} N "
                f"(at most {CONTACT_THRESHOLD_N:g} N)")
    return None


def WriteRunOutputs(out_dir: Path, metrics: dict, log: dict, figures: bool = True) -> None:
    """Writes log.npz, metrics.json (strict JSON: NaN as null) and the figures, each atomically.

    The figures are drawn into a temporary folder inside ``out_dir`` and
    renamed into it one by one, so each is whole or absent. Figures that
    fail leave ``figures_failure`` in metrics.json. An interrupt while
    writing (a second Ctrl-C) leaves the files already renamed, whole, and
    no part of the one being written.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with AtomicPath(out_dir / "log.npz") as tmp:
        np.savez_compressed(tmp, **log)
    WriteStrictJson(out_dir / "metrics.json", metrics)  # NaN and inf as null
    if figures:
        from grinding.evaluation.figures import MakeFigures

        with TemporaryFolder(out_dir, "figures") as drawn:
            try:
                MakeFigures(log, metrics, drawn)
            except Exception as e:  # noqa: BLE001 (the log and the metrics are on disk)
                metrics["figures_failure"] = f"{type(e).__name__}: {e}"
                WriteStrictJson(out_dir / "metrics.json", metrics)
            else:
                MoveInto(drawn, out_dir)
