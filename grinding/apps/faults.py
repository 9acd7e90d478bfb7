"""grinding-faults: the fault matrix on the default scenario."""

import contextlib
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
from grinding.config import DEFAULT_SCENARIO_NAME, ScenarioError
from grinding.config.interrupts import ExitCode, SignalName, TerminateAsInterrupt
from grinding.config.outputs import WriteText
from grinding.evaluation.fault_matrix import (
    FAULT_PHYSICS,
    FAULT_RUNS,
    FULL_TIMING,
    MATRIX,
    QUICK_TIMING,
    Markdown,
    QuickMatrix,
    RunMatrix,
    Verdicts,
)
from grinding.evaluation.folders import FAULTS_OUTPUTS, Joined
from grinding.evaluation.metrics import WriteStrictJson

EPILOG = """Each row is one grinding-sim --fault run in its own process; its outputs go into
--runs/ROW/. The report is faults.md and faults.json in --out. Both folders are held while
the matrix runs; one that holds an earlier matrix's files is refused unless --overwrite.
Ctrl-C or SIGTERM stops the running rows' runs (each writes what it logged).

examples:
  grinding-faults --jobs 2                   # ~6 min on 2 cores, into runs/faults-<date>-<time>/
  grinding-faults --jobs 2 --out benchmarks --overwrite  # regenerate the committed table
  grinding-faults --quick --only measurement_nan --out /tmp/faults   # one fast row (tests)

exit codes:
  0    every target of the matrix is met (faults.md lists them)
  1    some target is not met
  2    bad input: one line on stderr naming the option (or a folder it cannot have)
  130  interrupted (Ctrl-C): the rows' runs are stopped, the report is not written
  143  terminated (SIGTERM): the same"""


def main(argv=None) -> int:
    """Entry point of ``grinding-faults`` (exit codes: EPILOG)."""
    with TerminateAsInterrupt(), contextlib.ExitStack() as hold:
        try:
            return _Main(argv, hold)
        except KeyboardInterrupt as e:  # the rows' runs were stopped (grinding.evaluation.studies)
            print(f"grinding-faults: interrupted ({SignalName(e)})", file=sys.stderr)
            return ExitCode(e)


def _Main(argv, hold: contextlib.ExitStack) -> int:
    p = OneLineParser(prog="grinding-faults", epilog=EPILOG, description=(
        "Run the fault matrix (one run per injected fault, plus one without) on the default\n"
        "scenario and write its report, faults.md and faults.json."))
    p.add_argument("--only", default=None, metavar="ROWS",
                   help="comma-separated rows to run (default: all: "
                   + ", ".join(label for label, *_ in MATRIX) + ")")
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="runs at a time (default 1)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="where faults.md and faults.json go (default: a new folder under "
                   "runs/; the repository's committed table: --out benchmarks)")
    p.add_argument("--runs", type=Path, default=None, metavar="DIR",
                   help="where each row's run writes its outputs, DIR/ROW/ (default: a new "
                   "folder under runs/, the default --out's)")
    p.add_argument("--quick", action="store_true",
                   help="Short from 1 cm in front of the wall, faults at 2.8 s (tests)")
    p.add_argument("--overwrite", action="store_true",
                   help="--out or --runs holds an earlier matrix: remove its files (only those "
                   "the matrix writes) first")
    args = p.parse_args(argv)
    labels = [label for label, *_ in MATRIX]
    selected = labels if args.only is None else [x.strip() for x in args.only.split(",")]
    unknown = [x for x in selected if x not in labels]
    if unknown:
        p.error(f"--only: unknown row '{unknown[0]}' (known: {', '.join(labels)})")
    if args.jobs < 1:
        p.error(f"--jobs must be >= 1, got {args.jobs}")
    for option, folder in (("--out", args.out), ("--runs", args.runs)):
        if folder is not None and folder.exists() and not folder.is_dir():
            p.error(f"{option} {folder}: exists and is not a folder")
    try:
        if args.quick:
            name, overrides, rows = QuickMatrix(selected)
        else:
            name, overrides = DEFAULT_SCENARIO_NAME, ["camera.enabled=false", *FAULT_PHYSICS]
            rows = tuple(r for r in MATRIX if r[0] in selected)
    except ScenarioError as e:
        p.error(str(e))
    # The camera rows turn the camera on themselves (grinding-sim --distance camera).
    overrides = [o for o in overrides if not o.startswith("camera.enabled")]
    existing = "remove" if args.overwrite else "refuse"
    if args.out is None and args.runs is None:  # one new folder for both
        held = HoldFolder(p.prog, hold, NewRunFolder("faults-"),
                          Joined(FAULTS_OUTPUTS, FAULT_RUNS), existing=existing, fresh=True)
        if held is None:
            return 2
        out = runs = held.path
    elif args.out is not None and args.runs is not None and \
            args.out.resolve() == args.runs.resolve():
        if HoldFolder(p.prog, hold, args.out, Joined(FAULTS_OUTPUTS, FAULT_RUNS),
                      existing=existing) is None:
            return 2
        out = runs = args.out
    else:
        report = HoldFolder(p.prog, hold, args.out or NewRunFolder("faults-"), FAULTS_OUTPUTS,
                            existing=existing, fresh=args.out is None)
        held = report and HoldFolder(p.prog, hold, args.runs or NewRunFolder("faults-"),
                                     FAULT_RUNS, existing=existing, option="--runs",
                                     fresh=args.runs is None)
        if held is None:
            return 2
        out, runs = report.path, held.path
    print(f"grinding-faults: {len(rows)} runs of {name} into {runs}/", file=sys.stderr)
    results = RunMatrix(rows, name, overrides, runs, args.jobs,
                        echo=lambda line: print(line, file=sys.stderr, flush=True))
    command = "grinding-faults" + (" --quick" if args.quick else "") + (
        f" --only {args.only}" if args.only else "") + (
        f" --out {args.out}" if args.out is not None else "") + (
        " --overwrite" if args.overwrite else "")
    before = FileTimes(out)
    WriteText(out / "faults.md", Markdown(results, name, overrides, command,
                                          QUICK_TIMING if args.quick else FULL_TIMING))
    WriteStrictJson(out / "faults.json", {"scenario": name, "overrides": overrides,
                                          "rows": results})
    print(f"wrote {out}/: {DescribeFiles(WrittenSince(out, before))}", file=sys.stderr)
    return 0 if all(ok for _, ok in Verdicts(results)) else 1


if __name__ == "__main__":
    sys.exit(main())
