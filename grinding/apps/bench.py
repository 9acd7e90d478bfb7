"""grinding-bench: the controllers compared, and the loop's cost measured."""

import argparse
import contextlib
import math
import sys
from pathlib import Path

from grinding.apps.common import (
    DescribeFiles,
    FileTimes,
    HoldFolder,
    NewRunFolder,
    OneLineParser,
    WrittenSince,
)
from grinding.config import ScenarioError
from grinding.config.interrupts import ExitCode, SignalName, TerminateAsInterrupt
from grinding.control.baselines import CONTROLLER_NAMES
from grinding.evaluation.benchmark import RunBench, WriteResults
from grinding.evaluation.cells import Cell
from grinding.evaluation.contact_quality import SPEEDS_MM_S
from grinding.evaluation.folders import ABLATION_OUTPUTS, BENCH_OUTPUTS, IMPACT_OUTPUTS

EPILOG = """examples:
  grinding-bench --jobs 2                  # ~7 min on 2 cores, into runs/bench-<date>-<time>/
  grinding-bench --jobs 2 --out benchmarks --overwrite  # regenerate the committed results
  grinding-bench --quick --out /tmp/bench  # tiny durations (for the tests: not the figures)
  grinding-bench --ablation --jobs 2 --out benchmarks --overwrite  # the paper as printed
                                                                   # vs each addition
  grinding-bench --impact --jobs 2 --out benchmarks --overwrite    # the fair touch-down
                                                                   # study (~70 min)
  grinding-bench --impact --quick --out /tmp/impact  # one speed, noise and seed per row

--out is held while the bench runs; a folder that holds an earlier bench's files (with
--ablation or --impact, that study's) is refused unless --overwrite, which removes those only.

exit codes:
  0    the results were written (the targets met or not: see results.md)
  2    bad input: one line on stderr naming the option (or a folder it cannot have)
  130  interrupted (Ctrl-C): the runs are stopped, the results are not written
  143  terminated (SIGTERM): the same"""


def _parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="grinding-bench", epilog=EPILOG, description=(
        "Compare the controllers' contact quality (Short, at several approach speeds) and\n"
        "measure the loop's cost (Paper); write results.md, results.json and\n"
        "impact_vs_speed.png. With --ablation: the paper's law as printed against each\n"
        "of our additions instead (ablation.md, ablation.json)."))
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output folder (default: a new folder under runs/; the repository's "
                   "committed results: --out benchmarks)")
    p.add_argument("--quick", action="store_true",
                   help="tiny durations, one speed (for tests: not the figures)")
    p.add_argument("--jobs", type=int, default=1, metavar="N",
                   help="runs at a time for the contact-quality comparison and the ablation, "
                        "on a local Dask cluster (the cost measurements always run alone; "
                        "default %(default)s)")
    p.add_argument("--controllers", nargs="+", choices=CONTROLLER_NAMES,
                   default=list(CONTROLLER_NAMES), help="controllers to compare (default: all)")
    p.add_argument("--speeds", nargs="+", type=float, default=list(SPEEDS_MM_S),
                   metavar="MM_PER_S", help="approach speeds [mm/s] (default: %(default)s; "
                   "the paper's is added)")
    study = p.add_mutually_exclusive_group()
    study.add_argument("--ablation", action="store_true",
                       help="instead: the paper's law as printed, each addition alone, all, "
                       "and all less each, on Paper and Short (and UnknownTilt); the runs go "
                       "under runs/ablation/")
    study.add_argument("--impact", action="store_true",
                       help="instead: the fair impact study, the smooth transition against "
                       "the hard switch on the same felt contact and force law, at 5-100 mm/s, "
                       "two D_wall noises, 10 seeds or --seeds (impact.md, impact.json, "
                       "impact.png; runs under runs/impact/; with --quick one speed, noise and "
                       "seed)")
    p.add_argument("--seeds", type=int, default=None, metavar="N",
                   help="with --impact: seeds 0..N-1 per cell (default: 10)")
    p.add_argument("--resume", action="store_true",
                   help="with --impact: reuse the runs under runs/impact/ that finished with "
                   "the same settings (an interrupted study goes on)")
    p.add_argument("--overwrite", action="store_true",
                   help="--out holds earlier results: remove them (only the files the bench "
                   "writes) first")
    return p


def main(argv=None) -> int:
    """Entry point of ``grinding-bench`` (exit codes: EPILOG)."""
    args = _parser().parse_args(argv)
    with TerminateAsInterrupt(), contextlib.ExitStack() as hold:
        try:
            return _Main(args, hold)
        except KeyboardInterrupt as e:  # the runs were stopped (grinding.evaluation.studies)
            print(f"grinding-bench: interrupted ({SignalName(e)})", file=sys.stderr)
            return ExitCode(e)


def _Main(args: argparse.Namespace, hold: contextlib.ExitStack) -> int:
    if args.jobs < 1:
        print(f"grinding-bench: error: --jobs must be >= 1, got {args.jobs}", file=sys.stderr)
        return 2
    if args.seeds is not None and args.seeds < 1:
        print(f"grinding-bench: error: --seeds must be >= 1, got {args.seeds}", file=sys.stderr)
        return 2
    if (args.seeds is not None or args.resume) and not args.impact:
        print("grinding-bench: error: --seeds and --resume go with --impact", file=sys.stderr)
        return 2
    if not all(v > 0 and math.isfinite(v) for v in args.speeds):
        print(f"grinding-bench: error: --speeds must be > 0, got {args.speeds}", file=sys.stderr)
        return 2
    folder = HoldFolder("grinding-bench", hold, args.out or NewRunFolder("bench-"),
                        (ABLATION_OUTPUTS if args.ablation else IMPACT_OUTPUTS if args.impact
                         else BENCH_OUTPUTS),
                        existing="remove" if args.overwrite else "refuse",
                        fresh=args.out is None)
    if folder is None:
        return 2
    out = folder.path
    before = FileTimes(out)
    if args.impact:
        from grinding.evaluation.impact_study import RunImpactStudy, WriteImpact

        grid = dict(speeds_mm_s=(100.0,), noises_mm=(1.0,), seeds=(0,)) if args.quick else {}
        if args.seeds is not None:
            grid["seeds"] = tuple(range(args.seeds))
        results = RunImpactStudy(Path("runs") / "impact", workers=args.jobs,
                                 echo=lambda line: print(line, file=sys.stderr, flush=True),
                                 resume=args.resume, **grid)
        command = ("grinding-bench --impact" + (" --quick" if args.quick else "")
                   + (f" --seeds {args.seeds}" if args.seeds is not None else "")
                   + (f" --jobs {args.jobs}" if args.jobs > 1 else ""))
        WriteImpact(results, out, command)
        for t in results["targets"]:
            print(f"  {t['target']}: worst {Cell(t['worst'], 2)} ({t['op']} {t['goal']:g}): "
                  f"{'met' if t['met'] else 'not met'}")
        print(f"wrote {out}/: {DescribeFiles(WrittenSince(out, before))}")
        return 0
    if args.ablation:
        from grinding.evaluation.ablation import RunAblation, WriteAblation

        results = RunAblation(Path("runs") / "ablation", workers=args.jobs,
                              echo=lambda line: print(line, file=sys.stderr, flush=True))
        command = "grinding-bench --ablation" + (f" --jobs {args.jobs}" if args.jobs > 1 else "")
        WriteAblation(results, out, command)
        print(f"wrote {out}/: {DescribeFiles(WrittenSince(out, before))}")
        return 0
    try:
        results = RunBench(args.quick, args.jobs, tuple(args.controllers), tuple(args.speeds),
                           runs_dir=out / "runs")
    except ScenarioError as e:
        print(f"grinding-bench: error: {e}", file=sys.stderr)
        return 2
    WriteResults(results, out)
    print("targets:")
    for t in results["targets"]:
        print(f"  {t['target']}: {Cell(t['measured'], 2)} (goal {t['goal']}): "
              f"{'met' if t['met'] else 'not met'}")
    print(f"wrote {out}/: {DescribeFiles(WrittenSince(out, before))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
