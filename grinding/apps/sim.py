"""grinding-sim: run a grinding scenario (simulated, or an arm over LCM) and write its results."""

import argparse
import contextlib
import math
import signal
import sys
import time
from pathlib import Path

from grinding.apps.common import (
    DescribeFiles,
    FileTimes,
    HoldFolder,
    NewRunFolder,
    OneLineParser,
    WrittenSince,
)
from grinding.cell.faults import FAULT_NAMES
from grinding.config import (
    DEFAULT_SCENARIO_FILE,
    DEFAULT_SCENARIO_NAME,
    DefaultScenarioName,
    LoadScenario,
    RepeatPath,
    ScenarioError,
    ScenarioNames,
)
from grinding.config.interrupts import EndWithParent, ExitCode, SignalName, TerminateAsInterrupt
from grinding.control.baselines import CONTROLLER_NAMES

# The console's summary, window by window (grinding.evaluation.metrics):
# approach, touch-down, grinding (true and filtered force), the removal map.
SUMMARY = (
    ("free_space_error_max_mm", "free-space error max", "mm"),
    ("wall_distance_error_rms_mm", "D_wall error rms (approach)", "mm"),
    ("wall_distance_error_max_mm", "D_wall error max (approach)", "mm"),
    ("marker_lost_frames", "marker lost frames", ""),
    ("contact_speed_mm_s", "contact speed (at the touch)", "mm/s"),
    ("impact_excess_N", "impact: force over F_d, 0.1 s", "N"),
    ("impact_impulse_Ns", "impact: its impulse", "N.s"),
    ("touchdown_contact_losses", "contact losses (touch-down)", ""),
    ("ramp_lead_s", "ramp lead (+: began in free space)", "s"),
    ("touchdown_peak_N", "touch-down peak", "N"),
    ("force_error_ramp_max_N", "ramp error max (touch-down)", "N"),
    ("contact_force_max_N", "max contact force", "N"),
    ("contact_force_min_grinding_N", "min contact force (grinding)", "N"),
    ("force_error_true_rms_N", "true force error rms", "N"),
    ("force_error_true_max_N", "true force error max", "N"),
    ("force_error_rms_N", "filtered force error rms", "N"),
    ("force_error_max_N", "filtered force error max", "N"),
    ("path_error_rms_mm", "path error rms", "mm"), ("path_error_max_mm", "path error max", "mm"),
    ("cop_median_offset_mm", "centre of pressure, median", "mm"),
    ("wrist_torque_max_Nm", "wrist torque max (J5, J6)", "N.m"),
    ("removed_volume_mm3", "removed volume", "mm^3"),
    ("removal_depth_mean_um", "removal depth mean", "um"),
    ("removal_uniformity", "removal uniformity", ""),
    ("realtime_factor", "realtime factor", "x"),
)


EXIT_CODES = """exit codes:
  0    the path was completed
  1    it was not: the reason is printed (failure or safety stop) and in metrics.json
  2    bad input: one line on stderr naming the field or option; nothing run or written
       (an --out that cannot be made or written, that another run holds, or that holds
       an earlier run without --overwrite, too)
  130  interrupted (Ctrl-C): what was logged is written first
  143  terminated (SIGTERM): the same"""


def _epilog() -> str:
    names = ", ".join(ScenarioNames()) or "(the scenario file is unreadable)"
    return f"""scenarios in {DEFAULT_SCENARIO_FILE.name}: {names}
(a run's own scenario.yaml loads back with --scenario runs/NAME/scenario.yaml)

examples:
  grinding-sim --scenario-name Short --out runs/short
  grinding-sim --set task.force_N=60 --set "task.waypoints_m=[[-0.06, 0.0], [0.0, 0.0]]"
  grinding-sim --scenario-name Short --meshcat          # watch it live, then Ctrl-C

Every run writes into --out: scenario.yaml (the scenario after --set), metrics.json,
log.npz, the figures fig03..fig12 and replay.html (a Meshcat recording that opens
offline); the last line lists what was written. A folder holds one run: each file is
written whole or not at all, the folder is locked while the run writes, and a folder
that holds an earlier run is refused unless --overwrite.

{EXIT_CODES}"""


def _parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="grinding-sim", epilog=_epilog(), description=(
        "Run a grinding scenario: the paper's controller (or a baseline) on the simulated\n"
        "cell, or on a real arm over LCM (hardware.interface: lcm), and write its results."))
    p.add_argument("--scenario", type=Path, default=None, metavar="FILE",
                   help="scenario YAML file (default: models/scenarios/"
                   f"{DEFAULT_SCENARIO_FILE.name})")
    p.add_argument("--scenario-name", default=None, metavar="NAME",
                   help=f"which scenario of the file (default: {DEFAULT_SCENARIO_NAME}, or the "
                   "file's only scenario)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="dotted.path=value",
                   help="override a scenario field, e.g. --set task.force_N=60 (repeatable)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output folder, one run's alone (default: a new folder under runs/)")
    p.add_argument("--overwrite", action="store_true",
                   help="if --out holds an earlier run, remove its files (only those a run "
                   "writes) first; without it such a folder is refused")
    p.add_argument("--controller", choices=CONTROLLER_NAMES, default="smooth",
                   help="contact strategy: the paper's smooth transition (default) or a "
                   "baseline (see grinding.control.baselines)")
    p.add_argument("--distance", choices=["geometric", "camera"], default="geometric",
                   help="source of D_wall: the kinematics (default) or the tool camera's "
                   "ArUco marker (grinding.perception.camera_distance)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="simulated time [s] (default: the whole path)")
    p.add_argument("--repeat", type=int, default=1, metavar="N",
                   help="grind the path N times, back and forth (default: 1)")
    p.add_argument("--fault", dest="faults", action="append", default=[],
                   metavar="KIND[:param=value,...]",
                   help="inject a fault (repeatable; kinds and parameters in grinding.cell.faults: "
                   + ", ".join(FAULT_NAMES) + ")")
    p.add_argument("--meshcat", action="store_true",
                   help="show the run live in Meshcat (on localhost; its address is printed) "
                   "and keep serving it after the run until Ctrl-C")
    p.add_argument("--meshcat-wait", type=float, default=None, metavar="S",
                   help="with --meshcat (implied): serve S seconds after the run, then exit")
    p.add_argument("--no-replay", action="store_true", help="do not write replay.html")
    p.add_argument("--no-figures", action="store_true",
                   help="do not draw the figures (metrics.json and log.npz only)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--hardware-loopback", action="store_true",
                   help="run through the hardware chain: controller -> LCM -> FRI bridge -> "
                   "UDP 127.0.0.1 -> simulated KRC (grinding.diagrams.hardware_loopback)")
    return p


def main(argv=None) -> int:
    """Entry point of ``grinding-sim`` and ``python -m grinding`` (exit codes: EXIT_CODES).

    SIGTERM is handled as Ctrl-C; a run started by a sweep's worker ends with
    it (grinding.config.interrupts); the --out folder is held for the run.
    """
    EndWithParent()
    with TerminateAsInterrupt(), contextlib.ExitStack() as hold:
        return _Main(_parser().parse_args(argv), hold)


def _Main(args: argparse.Namespace, hold: contextlib.ExitStack) -> int:
    """main's job; ``hold`` keeps the output folder until main returns."""
    try:
        scenario, name, faults = _CheckedInput(args)
    except ScenarioError as e:
        print(f"grinding-sim: error: {e}", file=sys.stderr)
        return 2
    from grinding.evaluation.folders import RUN_OUTPUTS

    # Before anything is built: a folder this run cannot have is bad input.
    folder = HoldFolder("grinding-sim", hold, args.out or NewRunFolder(), RUN_OUTPUTS,
                        existing="remove" if args.overwrite else "refuse",
                        fresh=args.out is None)
    if folder is None:
        return 2
    out = folder.path
    before = FileTimes(out)
    try:
        from grinding.diagrams.meshcat_view import LocalMeshcat

        meshcat = LocalMeshcat() if args.meshcat or args.meshcat_wait is not None else None
        if meshcat is not None:
            print(f"Meshcat: {meshcat.web_url()} (the run, live)", file=sys.stderr)
        metrics = _Run(args, scenario, name, faults, out, meshcat)
    except ScenarioError as e:  # refused by the run itself (the hardware path's checks)
        folder.Release(discard=True)
        print(f"grinding-sim: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:
        print(f"grinding-sim: interrupted ({SignalName(e)}); wrote {out}/: "
              f"{DescribeFiles(WrittenSince(out, before))}", file=sys.stderr)
        return ExitCode(e)
    _PrintSummary(metrics, name, args.controller)
    print(f"wrote {out}/: {DescribeFiles(WrittenSince(out, before))}")
    if meshcat is not None:
        _Serve(meshcat, args.meshcat_wait, replayed=not args.no_replay)
    return 0 if metrics["completed"] else 1


def _CheckedInput(args: argparse.Namespace):
    """The run's scenario, its name and its faults, every option checked before a run.

    Raises:
        ScenarioError: Bad input (the message names the field or option).
    """
    overrides = list(args.overrides)
    if args.distance == "geometric":
        overrides.insert(0, "camera.enabled=false")  # nothing needs images
    else:
        overrides.insert(0, "camera.enabled=true")
    scenario = RepeatPath(LoadScenario(args.scenario, name=args.scenario_name,
                                       overrides=overrides), args.repeat)
    name = args.scenario_name or DefaultScenarioName(ScenarioNames(args.scenario))
    if args.distance == "camera":
        if (args.controller != "smooth" or args.hardware_loopback
                or scenario.hardware.interface != "simulation"):
            raise ScenarioError("--distance camera runs the smooth controller on the "
                                "simulated cell only")
        from grinding.perception.camera_calibration import CameraCalibrationFor

        CameraCalibrationFor(scenario.camera)  # a bad calibration file fails here
    from grinding.model.reach import CheckPathReachable, CheckWristHoldsTheForce

    CheckPathReachable(scenario)  # the start pose, then the whole path
    CheckWristHoldsTheForce(scenario)
    if args.duration is not None and not (args.duration > 0 and math.isfinite(args.duration)):
        raise ScenarioError(f"--duration must be > 0, got {args.duration}")
    if args.meshcat_wait is not None and not (args.meshcat_wait >= 0
                                              and math.isfinite(args.meshcat_wait)):
        raise ScenarioError(f"--meshcat-wait must be >= 0 seconds, got {args.meshcat_wait}")
    if ((args.meshcat or args.meshcat_wait is not None) and not args.hardware_loopback
            and scenario.hardware.interface != "simulation"):
        raise ScenarioError("--meshcat shows the simulated cell; the LCM interface "
                            "(hardware.interface: lcm) has none")
    if args.out is not None and args.out.exists() and not args.out.is_dir():
        raise ScenarioError(f"--out {args.out}: exists and is not a folder")
    if args.overwrite and args.out is None:
        raise ScenarioError("--overwrite replaces an earlier run in --out: name the folder")
    from grinding.cell.faults import CheckFaults, ParseFault
    from grinding.model.aruco_marker import EnsureMarkerTexture

    EnsureMarkerTexture(scenario.wall.marker)  # a missing texture fails here
    faults = [ParseFault(text) for text in args.faults]
    if faults and (args.hardware_loopback or scenario.hardware.interface != "simulation"):
        raise ScenarioError("--fault: faults are injected into the simulated cell only")
    CheckFaults(faults, scenario, args.distance, args.controller)
    return scenario, name, faults


def _Run(args: argparse.Namespace, scenario, name: str, faults: list, out: Path,
         meshcat) -> dict:
    """Runs the scenario into ``out``: through the hardware loopback, on a real arm over LCM,
    or on the simulated cell; returns its metrics."""
    from grinding.evaluation.run import RunScenario

    if args.hardware_loopback:
        from grinding.evaluation.hardware_runs import RunHardwareLoopback

        metrics, _ = RunHardwareLoopback(
            scenario, out, meshcat=meshcat, replay=not args.no_replay,
            figures=not args.no_figures, progress=not args.quiet, duration_s=args.duration,
            controller=args.controller, scenario_name=name)
    elif scenario.hardware.interface == "lcm":  # a real arm, through the bridge
        from grinding.evaluation.hardware_runs import RunOnLcm

        metrics, _ = RunOnLcm(scenario, out, progress=not args.quiet,
                              figures=not args.no_figures, controller=args.controller,
                              scenario_name=name)
    else:
        metrics, _ = RunScenario(scenario, out_dir=out, meshcat=meshcat,
                                 replay=not args.no_replay, figures=not args.no_figures,
                                 progress=not args.quiet, duration_s=args.duration,
                                 controller=args.controller, distance=args.distance,
                                 faults=faults, scenario_name=name)
    return metrics


def _PrintSummary(metrics: dict, name: str, controller: str) -> None:
    """Prints the run's outcome, its events in time order and the SUMMARY metrics."""
    print(f"scenario {name}, controller {controller}: completed={metrics['completed']}")
    if metrics.get("safety_stop"):
        print(f"  safety stop: {metrics['safety_stop']} at "
              f"{metrics['safety_trip_time_s']:.3f} s (final mode "
              f"{metrics['safety_mode_final']})")
    if metrics.get("failure"):
        print(f"  failure: {metrics['failure']}")
    if metrics.get("figures_failure"):
        print(f"  figures not written: {metrics['figures_failure']}")
    from grinding.evaluation.metrics import EventsInOrder

    for _, label, value in EventsInOrder(metrics):  # what happened when, in time order
        print(f"  {label:46s} {value:8.3f} s")
    for key, label, unit in SUMMARY:
        value = metrics.get(key, math.nan)
        print(f"  {label:34s} {math.nan if value is None else value:10.3f} {unit}")


def _Serve(meshcat, wait_s: float | None, replayed: bool) -> None:
    """Keeps the Meshcat server (and this process) up for ``wait_s`` seconds, or until Ctrl-C.

    SIGTERM ends it the same way (main's TerminateAsInterrupt: a process
    started in the background of a script inherits SIGINT ignored, and
    Ctrl-C cannot reach it).
    """
    how = "until Ctrl-C" if wait_s is None else f"for {wait_s:g} s (or until Ctrl-C)"
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        how += " (this process ignores Ctrl-C, as its parent asked: stop it with SIGTERM)"
    replay = "; its Animations panel replays it" if replayed else ""
    print(f"Meshcat: serving the run at {meshcat.web_url()} {how}{replay}", file=sys.stderr,
          flush=True)
    deadline = math.inf if wait_s is None else time.monotonic() + wait_s
    try:
        while (left := deadline - time.monotonic()) > 0:
            time.sleep(min(left, 0.5))
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    sys.exit(main())
