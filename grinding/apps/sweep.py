"""``grinding-sweep SPEC.yaml --out DIR``: a study of many runs on Dask."""

import argparse
import sys
from pathlib import Path

from grinding.apps.common import OneLineParser
from grinding.config import ScenarioError
from grinding.evaluation.sweep import (
    FailedToRun,
    LoadSweepSpec,
    ReadResultsCsv,
    ReportMarkdown,
    SpecPoints,
    SpecRun,
)


def _parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="grinding-sweep", description=(
        "Run every point of a study (a grid of --set values, or a list of points) as its own "
        "grinding-sim run on Dask, and collect one row per point in DIR/results.csv."),
        epilog=("exit codes: 0 every point ran (completed, not completed, or refused at load "
                "with exit 2: see results.csv), 1 a point failed to run, 2 bad input, 130 "
                "interrupted (the finished rows are kept). "
                "Spec format: the module doc of grinding.evaluation.sweep."))
    p.add_argument("spec", type=Path, help="the study's SPEC.yaml")
    p.add_argument("--out", type=Path, required=True,
                   help="folder for one subfolder per point and results.csv")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a running Dask scheduler (e.g. tcp://10.0.0.5:8786); default: a "
                   "local cluster on this machine")
    p.add_argument("--workers", type=int, default=None,
                   help="points at a time on the local cluster (default: the CPU count)")
    p.add_argument("--report", type=Path, default=None,
                   help="also write a markdown report of every point against the spec's "
                   "bounds (default: DIR/results.md)")
    p.add_argument("--report-only", action="store_true",
                   help="run nothing: write the report again from DIR/results.csv (after the "
                   "spec's description or bounds changed)")
    return p


def main(argv=None) -> int:
    """Entry point of ``grinding-sweep``."""
    args = _parser().parse_args(argv)
    try:
        if args.workers is not None and args.workers < 1:
            raise ScenarioError(f"--workers must be >= 1, got {args.workers}")
        if args.scheduler and args.workers is not None:
            raise ScenarioError("--workers sizes the local cluster; a --scheduler has its own")
        spec = LoadSweepSpec(args.spec)
        n = len(SpecPoints(spec))
    except ScenarioError as e:
        print(f"grinding-sweep: error: {e}", file=sys.stderr)
        return 2
    csv = args.out / "results.csv"
    if args.report_only and not csv.is_file():
        print(f"grinding-sweep: error: --report-only: no {csv}", file=sys.stderr)
        return 2
    if not args.report_only:
        print(f"grinding-sweep: {n} points into {args.out}/", file=sys.stderr)
    try:
        rows = (ReadResultsCsv(csv) if args.report_only else
                SpecRun(spec, args.out, args.scheduler, args.workers,
                        echo=lambda line: print(line, file=sys.stderr, flush=True)))
    except ScenarioError as e:
        print(f"grinding-sweep: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"grinding-sweep: interrupted; the finished rows are in {args.out}/results.csv",
              file=sys.stderr)
        return 130
    report = args.report or args.out / "results.md"
    report.parent.mkdir(parents=True, exist_ok=True)
    command = "grinding-sweep " + " ".join(
        a for a in (argv if argv is not None else sys.argv[1:]) if a != "--report-only")
    report.write_text(ReportMarkdown(spec, rows, command, spec.columns))
    failed = [r for r in rows if FailedToRun(r)]
    print(f"wrote {args.out}/results.csv and {report} ({len(rows)} rows, "
          f"{len(failed)} failed to run)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
