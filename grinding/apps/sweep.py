"""``grinding-sweep SPEC.yaml --out DIR``: a study of many runs on Dask."""

import argparse
import contextlib
import math
import sys
from pathlib import Path

from grinding.apps.common import HoldFolder, OneLineParser
from grinding.config import ScenarioError
from grinding.config.interrupts import ExitCode, SignalName, TerminateAsInterrupt
from grinding.config.outputs import WriteText
from grinding.evaluation.folders import SWEEP_OUTPUTS
from grinding.evaluation.studies import (
    HEARTBEAT_TIMEOUT_S,
    CheckSpecScenarios,
    CloseClient,
    FailedToRun,
    LoadSweepSpec,
    MakeClient,
    ReadResultsCsv,
    ReportMarkdown,
    SpecPoints,
    SpecRun,
)

EPILOG = """A study's folder holds one study: the spec (spec.yaml, with its hash), one row per
point in results.csv (written again, atomically, as each point finishes), the report and
one run folder per point. A folder that holds a study is refused unless --resume (run only
the points without a row: a finished point is never run again) or --overwrite. A point
whose worker is lost runs once more on another worker, then is a row with its error; a
point with no report from its worker for --heartbeat-timeout seconds counts as lost.
Ctrl-C or SIGTERM stops every running point's run (each writes what it logged).

exit codes:
  0    every point ran (completed, not completed, or refused at load with exit 2: see
       results.csv)
  1    a point failed to run
  2    bad input: one line on stderr naming the field or option (the spec is checked whole
       first: every grid key and value, and every point, loaded as a scenario); nothing run
  130  interrupted (Ctrl-C): the finished rows are kept, the running points' runs stopped
  143  terminated (SIGTERM): the same

examples:
  grinding-sweep examples/force_sweep.yaml --out runs/force-sweep --workers 2
  grinding-sweep examples/force_sweep.yaml --out runs/force-sweep --resume   # after Ctrl-C
  grinding-sweep benchmarks/robustness.yaml --out runs/robustness \
      --report benchmarks/robustness.md                # regenerate a committed study
  grinding-sweep SPEC.yaml --out DIR --scheduler tcp://10.0.0.5:8786   # a user's cluster

The SPEC format, with an example: docs/sweeps.md (grinding.evaluation.studies.SweepSpec)."""


def _parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="grinding-sweep", description=(
        "Run every point of a study (a grid of --set values, or a list of points) as its own\n"
        "grinding-sim run on Dask, and collect one row per point in DIR/results.csv."),
        epilog=EPILOG)
    p.add_argument("spec", type=Path, metavar="SPEC", help="the study's SPEC.yaml")
    p.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="folder for one subfolder per point and results.csv")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a running Dask scheduler (e.g. tcp://10.0.0.5:8786); default: a "
                   "local cluster on this machine")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="points at a time on the local cluster (default: the CPU count)")
    p.add_argument("--report", type=Path, default=None, metavar="FILE",
                   help="also write a markdown report of every point against the spec's "
                   "bounds (default: DIR/results.md)")
    p.add_argument("--report-only", action="store_true",
                   help="run nothing: write the report again from DIR/results.csv (after the "
                   "spec's description or bounds changed)")
    p.add_argument("--resume", action="store_true",
                   help="finish the study in DIR: run only the points without a row in its "
                   "results.csv (the spec must be the one it started with)")
    p.add_argument("--overwrite", action="store_true",
                   help="DIR holds a study: remove its files (only those a study writes) and "
                   "start again")
    p.add_argument("--heartbeat-timeout", type=float, default=HEARTBEAT_TIMEOUT_S, metavar="S",
                   help="a running point without a report from its worker for S seconds "
                   "counts as lost (default: %(default)g)")
    return p


def main(argv=None) -> int:
    """Entry point of ``grinding-sweep`` (exit codes: EPILOG)."""
    args = _parser().parse_args(argv)
    command = "grinding-sweep " + " ".join(
        a for a in (argv if argv is not None else sys.argv[1:])
        if a not in ("--report-only", "--resume"))
    with TerminateAsInterrupt(), contextlib.ExitStack() as hold:
        try:
            return _Main(args, hold, command)
        except KeyboardInterrupt as e:  # before or after the points ran
            print(f"grinding-sweep: interrupted ({SignalName(e)})", file=sys.stderr)
            return ExitCode(e)


def _Main(args: argparse.Namespace, hold: contextlib.ExitStack, command: str) -> int:
    try:
        if args.workers is not None and args.workers < 1:
            raise ScenarioError(f"--workers must be >= 1, got {args.workers}")
        if args.scheduler and args.workers is not None:
            raise ScenarioError("--workers sizes the local cluster; a --scheduler has its own")
        if sum((args.resume, args.overwrite, args.report_only)) > 1:
            raise ScenarioError("--resume, --overwrite and --report-only exclude each other")
        if not (args.heartbeat_timeout > 0 and math.isfinite(args.heartbeat_timeout)):
            raise ScenarioError(f"--heartbeat-timeout must be > 0 seconds, got "
                                f"{args.heartbeat_timeout}")
        spec = LoadSweepSpec(args.spec)
        n = len(SpecPoints(spec))
        if not args.report_only:
            CheckSpecScenarios(spec)  # the whole spec, before anything runs or is written
    except ScenarioError as e:
        print(f"grinding-sweep: error: {e}", file=sys.stderr)
        return 2
    csv = args.out / "results.csv"
    if args.report_only:
        if not csv.is_file():
            print(f"grinding-sweep: error: --report-only: no {csv}", file=sys.stderr)
            return 2
        if not HoldFolder("grinding-sweep", hold, args.out, SWEEP_OUTPUTS, existing="keep"):
            return 2
        rows = ReadResultsCsv(csv)
    else:
        try:  # an unreachable scheduler is bad input, reported before anything is written
            client = MakeClient(args.scheduler, args.workers)
        except ScenarioError as e:
            print(f"grinding-sweep: error: {e}", file=sys.stderr)
            return 2
        hold.callback(CloseClient, client)
        existing = "keep" if args.resume else "remove" if args.overwrite else "refuse"
        if not HoldFolder("grinding-sweep", hold, args.out, SWEEP_OUTPUTS, existing=existing):
            return 2
        print(f"grinding-sweep: {n} points into {args.out}/", file=sys.stderr, flush=True)
        try:
            rows = SpecRun(spec, args.out, client=client, resume=args.resume,
                           heartbeat_timeout_s=args.heartbeat_timeout,
                           echo=lambda line: print(line, file=sys.stderr, flush=True))
        except ScenarioError as e:
            print(f"grinding-sweep: error: {e}", file=sys.stderr)
            return 2
        except KeyboardInterrupt as e:
            print(f"grinding-sweep: interrupted ({SignalName(e)}); the finished rows are in "
                  f"{csv} (grinding-sweep {args.spec} --out {args.out} --resume finishes the "
                  "study)", file=sys.stderr)
            return ExitCode(e)
    report = args.report or args.out / "results.md"
    report.parent.mkdir(parents=True, exist_ok=True)
    WriteText(report, ReportMarkdown(spec, rows, command, spec.columns))
    failed = [r for r in rows if FailedToRun(r)]
    print(f"wrote {args.out}/results.csv and {report} ({len(rows)} rows, "
          f"{len(failed)} failed to run)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
