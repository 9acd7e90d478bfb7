"""grinding-replay: a recorded LCM log fed through the controller offline."""

import argparse
import contextlib
import json
import math
import sys
from pathlib import Path

from grinding.apps.common import DescribeFiles, FileTimes, HoldFolder, OneLineParser, WrittenSince
from grinding.config.interrupts import ExitCode, SignalName, TerminateAsInterrupt
from grinding.control.baselines import CONTROLLER_NAMES

EXIT_CODES = """exit codes:
  0    replayed: the controller sent the recorded commands again
  1    replayed, but the commands differ (or the controller failed)
  2    bad input: no log, no scenario, no controller name, or no status in the log; or an
       --out that cannot be written, that another run holds, or that holds an earlier
       replay without --overwrite
  130  interrupted (Ctrl-C); 143 terminated (SIGTERM): nothing more is written"""


def _parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="grinding-replay", description=(
        "Replay an LCM log (lcm.log of a hardware or loopback run) through the controller\n"
        "offline, check that it sends the recorded commands again, and regenerate the\n"
        "metrics and figures from the measured data."), epilog=(
        "example:\n  grinding-replay runs/arm/lcm.log --out runs/arm/replay\n\n" + EXIT_CODES))
    p.add_argument("log", type=Path, help="LCM log of a run (lcm.log)")
    p.add_argument("--scenario", type=Path, default=None, metavar="FILE",
                   help="scenario file (default: the run's scenario.yaml beside the log)")
    p.add_argument("--scenario-name", default=None, metavar="NAME",
                   help="which scenario of --scenario (default: Paper, or the file's only one)")
    p.add_argument("--controller", choices=CONTROLLER_NAMES, default=None,
                   help="the controller to replay through (default: the one the run used, "
                   "from metrics.json beside the log)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output folder (default: replay/ beside the log)")
    p.add_argument("--no-figures", action="store_true", help="metrics and log.npz only")
    p.add_argument("--overwrite", action="store_true",
                   help="--out holds an earlier replay: remove its files (only those a replay "
                   "writes) first")
    return p


def RunController(log: Path) -> str:
    """The controller a run used, from the metrics.json beside its LCM log.

    Raises:
        ScenarioError: No metrics.json there, or none naming the controller.
    """
    from grinding.config import ScenarioError

    path = log.parent / "metrics.json"
    try:
        name = json.loads(path.read_text()).get("controller")
    except (OSError, ValueError, AttributeError):
        name = None
    if name not in CONTROLLER_NAMES:
        raise ScenarioError(f"no metrics.json beside {log} naming the run's controller; "
                            "pass --controller")
    return name


def main(argv=None) -> int:
    """Entry point of ``grinding-replay`` (exit codes: EXIT_CODES)."""
    from grinding.config import LoadScenario, ScenarioError

    args = _parser().parse_args(argv)
    try:
        if not args.log.is_file():
            raise ScenarioError(f"no LCM log at {args.log}")
        if args.scenario is None:
            beside = args.log.parent / "scenario.yaml"
            if not beside.is_file():
                raise ScenarioError(f"no scenario.yaml beside {args.log}; pass --scenario")
            scenario = LoadScenario(beside)
        else:
            scenario = LoadScenario(args.scenario, name=args.scenario_name)
        controller = args.controller or RunController(args.log)
    except ScenarioError as e:
        print(f"grinding-replay: error: {e}", file=sys.stderr)
        return 2
    from grinding.evaluation.folders import REPLAY_OUTPUTS
    from grinding.evaluation.hardware_runs import ReplayLog

    with TerminateAsInterrupt(), contextlib.ExitStack() as hold:
        folder = HoldFolder("grinding-replay", hold, args.out or args.log.parent / "replay",
                            REPLAY_OUTPUTS, existing="remove" if args.overwrite else "refuse")
        if folder is None:
            return 2
        out = folder.path
        before = FileTimes(out)
        try:
            metrics, _ = ReplayLog(scenario, args.log, out, figures=not args.no_figures,
                                   controller=controller)
        except ValueError as e:
            folder.Release(discard=True)
            print(f"grinding-replay: error: {e}", file=sys.stderr)
            return 2
        except KeyboardInterrupt as e:
            print(f"grinding-replay: interrupted ({SignalName(e)}); wrote {out}/: "
                  f"{DescribeFiles(WrittenSince(out, before))}", file=sys.stderr)
            return ExitCode(e)
    diff = metrics["replay_command_max_diff"]
    print(f"replayed {metrics['replay_statuses']} status messages through {controller}: "
          f"{metrics['replay_commands_compared']} commands compared, max difference {diff:.3g}")
    if metrics.get("failure"):
        print(f"  failure: {metrics['failure']}")
    for key in ("force_error_rms_N", "force_error_max_N", "path_error_rms_mm",
                "path_error_max_mm"):
        value = metrics.get(key, math.nan)
        print(f"  {key:22s} {value if value is not None else math.nan:10.3f}")
    print(f"wrote {out}/: {DescribeFiles(WrittenSince(out, before))}")
    return 0 if metrics["replay_commands_match"] else 1


if __name__ == "__main__":
    sys.exit(main())
