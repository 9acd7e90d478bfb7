"""Studies of many runs on Dask: ``grinding-sweep``, and the engine the bench and faults share.

A study is a list of points; each point is one ``grinding-sim`` run (its own
process, ``python -m grinding``, so a run that dies takes nothing else with
it) with its ``--set`` overrides and options, writing the usual run outputs
into its own folder. The points run on a Dask ``distributed`` cluster: a
``LocalCluster`` on this machine by default (one worker per point at a
time), or the scheduler at ``--scheduler ADDRESS`` for a study larger than
one machine (its workers need the project installed, and ``--out`` on a
filesystem they share with the client if the folders are to land in one
place; the rows come back to the client either way).

As each point finishes, its row (the point's values, every scalar of its
``metrics.json``, its exit code and, if it failed, its error) is printed and
``results.csv`` is written again with every finished row, so an interrupted
study keeps what it finished. A point that fails, or whose worker dies, is a
row with its error, never a lost study.

SPEC.yaml for ``grinding-sweep`` (``SweepSpec``)::

    scenario: path/to/file.yaml        # optional: the project's scenarios
    scenario_name: Short
    set: ["camera.enabled=false"]     # for every point
    grid:                              # the Cartesian product, in key order
      task.force_N: [40, 80]
      wall.pitch_deg: [-5, 0, 5]
    # or points: [["task.force_N=40"], ["task.force_N=80", "tool.spindle_rpm=9000"]]
    controller: smooth                 # optional run options
    distance: geometric
    duration_s: null
    figures: false
    replay: false
    bounds: {force_error_rms_N: {max: 2.0}}    # optional: the report's verdicts
    columns: [removal_uniformity]              # optional: more metrics in the report
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from grinding.config import ScenarioError
from grinding.config.loading import LoadYaml


@dataclass
class SweepPoint:
    """One run of a study: its folder name, overrides, the values it stands for, options."""

    name: str
    sets: list[str]
    values: dict = field(default_factory=dict)
    controller: str = "smooth"
    distance: str = "geometric"
    duration_s: float | None = None
    faults: tuple[str, ...] = ()


@dataclass
class SweepSpec:
    """A study as ``grinding-sweep`` reads it from YAML (see the module doc)."""

    scenario_name: str = "Paper"
    scenario: str | None = None
    set: list[str] = field(default_factory=list)
    grid: dict = field(default_factory=dict)
    points: list = field(default_factory=list)
    controller: str = "smooth"
    distance: str = "geometric"
    duration_s: float | None = None
    figures: bool = False
    replay: bool = False
    # Optional bounds for the report: metric -> {"max": x} and/or {"min": x}
    # (a true/false metric: {"equals": true}).
    bounds: dict = field(default_factory=dict)
    # Metrics shown in the report beside the bounded ones.
    columns: list = field(default_factory=list)
    # The report's title and a paragraph above its table.
    title: str = ""
    description: str = ""
    # For a ``points`` spec: a point's ``set`` text ("a=1; b=2", its overrides
    # joined by "; ") -> why it misses a bound and what fixes it, shown in its
    # verdict when it misses (the report counts the misses without one).
    causes: dict = field(default_factory=dict)


def _FormatValue(value) -> str:
    """A grid value as ``--set`` text (YAML flow style for lists)."""
    if isinstance(value, str):
        return value
    return yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()


def LoadSweepSpec(path: Path) -> SweepSpec:
    """Reads and checks a SPEC.yaml; ScenarioError names the offending field."""
    path = Path(path)
    try:
        data = LoadYaml(path.read_text())
    except OSError as e:
        raise ScenarioError(f"sweep spec {path}: {e.strerror or e}") from None
    except yaml.YAMLError as e:
        raise ScenarioError(f"sweep spec {path} is not valid YAML: "
                            f"{str(e).splitlines()[0]}") from None
    if not isinstance(data, dict):
        raise ScenarioError(f"sweep spec {path}: must be a mapping of fields")
    known = set(SweepSpec.__dataclass_fields__)
    for key in data:
        if key not in known:
            raise ScenarioError(f"sweep spec field '{key}' is unknown "
                                f"(known: {', '.join(sorted(known))})")
    spec = SweepSpec(**data)
    if not isinstance(spec.set, list) or not all(isinstance(s, str) for s in spec.set):
        raise ScenarioError("sweep spec field 'set': must be a list of 'dotted.path=value'")
    if not isinstance(spec.grid, dict) or not all(
            isinstance(v, list) and v for v in spec.grid.values()):
        raise ScenarioError("sweep spec field 'grid': must map dotted keys to non-empty lists")
    if not isinstance(spec.points, list) or not all(
            isinstance(p, list) and all(isinstance(s, str) for s in p) for p in spec.points):
        raise ScenarioError("sweep spec field 'points': must be a list of lists of "
                            "'dotted.path=value'")
    if bool(spec.grid) == bool(spec.points):
        raise ScenarioError("sweep spec: give exactly one of 'grid' and 'points'")
    if not isinstance(spec.columns, list) or not all(isinstance(c, str) for c in spec.columns):
        raise ScenarioError("sweep spec field 'columns': must be a list of metric names")
    for key, bound in spec.bounds.items():
        if not isinstance(bound, dict) or not bound or not set(bound) <= {"max", "min", "equals"}:
            raise ScenarioError(f"sweep spec field 'bounds.{key}': must be a mapping of max, "
                                "min or equals")
    if not isinstance(spec.causes, dict) or not all(
            isinstance(k, str) and isinstance(v, str) for k, v in spec.causes.items()):
        raise ScenarioError("sweep spec field 'causes': must map a point's set text to a cause")
    if spec.causes:
        if spec.grid:
            raise ScenarioError("sweep spec field 'causes': only for a 'points' spec")
        known_points = {"; ".join(p) for p in spec.points}
        for key in spec.causes:
            if key not in known_points:
                raise ScenarioError(f"sweep spec field 'causes': '{key}' is none of the "
                                    "points (their overrides joined by '; ')")
    if spec.scenario is not None:
        scenario = Path(spec.scenario)
        if not scenario.is_absolute():
            scenario = path.parent / scenario
        spec.scenario = str(scenario)
    return spec


def SpecPoints(spec: SweepSpec) -> list[SweepPoint]:
    """The spec's points: the grid's Cartesian product, or its list of points."""
    common = dict(controller=spec.controller, distance=spec.distance,
                  duration_s=spec.duration_s)
    if spec.grid:
        keys = list(spec.grid)
        out = []
        for i, combo in enumerate(itertools.product(*(spec.grid[k] for k in keys))):
            sets = [f"{k}={_FormatValue(v)}" for k, v in zip(keys, combo, strict=True)]
            out.append(SweepPoint(f"point-{i:03d}", sets, dict(zip(keys, combo, strict=True)),
                                  **common))
        return out
    return [SweepPoint(f"point-{i:03d}", list(p), {"set": "; ".join(p)}, **common)
            for i, p in enumerate(spec.points)]


def ScalarMetrics(metrics: dict) -> dict:
    """The scalar (number, bool, string or null) entries of a metrics.json."""
    return {k: v for k, v in metrics.items()
            if v is None or isinstance(v, (int, float, str, bool))}


def RunPoint(point: SweepPoint, out_dir: str, scenario_name: str, scenario: str | None,
             common_sets: Sequence[str], figures: bool, replay: bool,
             summarize: Callable[[SweepPoint, Path, int], dict] | None = None) -> dict:
    """Runs one point as ``python -m grinding`` and returns its row.

    A top-level function: it runs on a Dask worker. The row holds the
    point's name and values, ``exit_code`` (grinding-sim's: 0 completed, 1
    not, 2 bad input), ``error`` (the last stderr line of a run that did not
    exit 0 or 1, or why it did not run), ``wall_time_s``, and the scalars of
    its ``metrics.json``; ``summarize(point, folder, exit_code)``, if given,
    adds its own entries (computed on the worker, beside the run's files).
    """
    folder = Path(out_dir) / point.name
    argv = [sys.executable, "-m", "grinding", "--scenario-name", scenario_name,
            "--out", str(folder), "--quiet", "--controller", point.controller,
            "--distance", point.distance]
    if scenario is not None:
        argv += ["--scenario", str(scenario)]
    if point.duration_s is not None:
        argv += ["--duration", str(point.duration_s)]
    if not replay:
        argv.append("--no-replay")
    if not figures:
        argv.append("--no-figures")
    for text in [*common_sets, *point.sets]:
        argv += ["--set", text]
    for fault in point.faults:
        argv += ["--fault", fault]
    row = {"point": point.name, **point.values}
    start = time.perf_counter()
    try:
        result = subprocess.run(argv, capture_output=True, text=True)
        code, stderr = result.returncode, result.stderr
    except OSError as e:
        code, stderr = -1, f"cannot start grinding-sim: {e}"
    row["wall_time_s"] = time.perf_counter() - start
    row["exit_code"] = code
    lines = [line for line in stderr.splitlines() if line.strip()]
    metrics_file = folder / "metrics.json"
    # Exit 1 is "ran, did not complete" only with a metrics.json beside it: a
    # Python that dies on start (a traceback, a broken venv) exits 1 too.
    ran = code in (0, 1) and metrics_file.is_file()
    row["error"] = None if ran else (lines[-1] if lines else f"exit code {code}, no metrics.json")
    if not ran and lines:
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "stderr.txt").write_text(stderr)
    if metrics_file.is_file():
        try:
            row.update(ScalarMetrics(json.loads(metrics_file.read_text())))
        except (OSError, ValueError) as e:
            row["error"] = row["error"] or f"metrics.json unreadable: {e}"
    if summarize is not None:
        try:
            row.update(summarize(point, folder, code))
        except Exception as e:  # noqa: BLE001 (the row says why)
            row["error"] = row["error"] or f"summary: {type(e).__name__}: {e}"
    return row


def ReadResultsCsv(path: Path) -> list[dict]:
    """The rows of a results.csv (WriteResultsCsv), typed: numbers, true/false, None for empty."""
    def typed(text: str):
        if text == "":
            return None
        if text in ("True", "False"):
            return text == "True"
        try:
            return int(text)
        except ValueError:
            pass
        try:
            return float(text)
        except ValueError:
            return text

    with Path(path).open(newline="") as f:
        return [{k: typed(v) for k, v in row.items()} for row in csv.DictReader(f)]


def WriteResultsCsv(path: Path, rows: list[dict]) -> None:
    """Writes the rows (sorted by point) with the union of their keys as columns."""
    rows = sorted(rows, key=lambda r: str(r.get("point", "")))
    columns: list[str] = []
    for row in rows:
        for key in row:
            if key not in columns:
                columns.append(key)
    tmp = Path(path).with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in columns})
    os.replace(tmp, path)


def MakeClient(scheduler: str | None = None, workers: int | None = None):
    """A Dask client: on the scheduler at ``scheduler``, or on a new LocalCluster.

    The local cluster's workers are threads of this process (each point runs
    in its own ``grinding-sim`` process anyway), ``workers`` of them
    (default: this machine's CPU count), with no dashboard.
    """
    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as e:
            raise ScenarioError(f"--scheduler {scheduler}: cannot connect: {e}") from None
    n = workers if workers is not None else (os.cpu_count() or 1)
    cluster = LocalCluster(n_workers=1, threads_per_worker=max(1, n), processes=False,
                           dashboard_address=None)
    return Client(cluster)


def RunPoints(points: Sequence[SweepPoint], out_dir: Path, *, scenario_name: str,
              scenario: str | None = None, common_sets: Sequence[str] = (),
              figures: bool = False, replay: bool = False, summarize=None,
              scheduler: str | None = None, workers: int | None = None,
              csv_path: Path | None = None, echo: Callable[[str], None] | None = print
              ) -> list[dict]:
    """Runs the points on Dask and returns their rows in the points' order.

    Rows are echoed as they finish and ``csv_path`` (default
    ``out_dir/results.csv``; None-able through ``csv_path=False``) is
    rewritten after each. On KeyboardInterrupt the unfinished points are
    cancelled, the CSV keeps the finished rows, and the interrupt goes on.
    """
    from dask.distributed import as_completed

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_file = out_dir / "results.csv" if csv_path is None else csv_path
    names = [p.name for p in points]
    if len(set(names)) != len(names):
        raise ValueError("every sweep point needs its own name")
    client = MakeClient(scheduler, workers)
    rows: dict[str, dict] = {}
    try:
        futures = {client.submit(RunPoint, p, str(out_dir), scenario_name, scenario,
                                 list(common_sets), figures, replay, summarize,
                                 pure=False, retries=0, key=f"point-{p.name}-{time.time_ns()}"):
                   p for p in points}
        try:
            for future in as_completed(futures):
                point = futures[future]
                try:
                    row = future.result()
                except Exception as e:  # noqa: BLE001 (a dead worker: a row with its error)
                    row = {"point": point.name, **point.values, "exit_code": -1,
                           "error": f"{type(e).__name__}: {e}"}
                rows[point.name] = row
                if echo is not None:
                    echo(_Line(row, len(rows), len(points), point.values))
                if csv_file:
                    WriteResultsCsv(csv_file, list(rows.values()))
        except KeyboardInterrupt:
            for future in futures:
                future.cancel()
            raise
    finally:
        client.close()
        if client.cluster is not None:
            client.cluster.close()
    return [rows[n] for n in names if n in rows]


def FailedToRun(row: dict) -> bool:
    """Whether a point failed to run: neither a run (exit 0 or 1 with its
    metrics) nor a refusal at load (exit 2)."""
    code = row.get("exit_code")
    return code not in (0, 1, 2) or (code != 2 and bool(row.get("error")))


def _Line(row: dict, done: int, total: int, values: dict) -> str:
    code = row.get("exit_code")
    if code == 2:
        status = f"refused at load: {row.get('error')}"
    elif FailedToRun(row):
        status = f"failed: {row.get('error')}"
    elif code == 0:
        status = "completed"
    elif code == 1:
        status = f"not completed ({row.get('failure') or row.get('safety_stop') or 'see metrics'})"
    else:
        status = f"failed: {row.get('error')}"
    text = ", ".join(f"{k}={v}" for k, v in values.items())
    return f"[{done}/{total}] {row.get('point')} {text}: {status}"


def SpecRun(spec: SweepSpec, out_dir: Path, scheduler: str | None = None,
            workers: int | None = None, echo=print) -> list[dict]:
    """Runs a ``grinding-sweep`` spec into ``out_dir`` (its points, results.csv, spec.yaml)."""
    points = SpecPoints(spec)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "spec.yaml").write_text(yaml.safe_dump(
        {k: getattr(spec, k) for k in SweepSpec.__dataclass_fields__}, sort_keys=False))
    return RunPoints(points, out_dir, scenario_name=spec.scenario_name, scenario=spec.scenario,
                     common_sets=spec.set, figures=spec.figures, replay=spec.replay,
                     scheduler=scheduler, workers=workers, echo=echo)


def Finite(value) -> float:
    """A row's value as a float (NaN for empty, null or text)."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        return math.nan
    return x if np.isfinite(x) else math.nan


def Violations(row: dict, bounds: dict) -> list[str]:
    """The bounds a row misses, as text (a missing or null metric misses its bound)."""
    out = []
    for key, bound in bounds.items():
        value = row.get(key)
        if "equals" in bound:
            if value != bound["equals"]:
                out.append(f"{key} = {value} (needs {bound['equals']})")
            continue
        x = Finite(value)
        if math.isnan(x):
            out.append(f"{key} missing")
        elif "max" in bound and x > bound["max"]:
            out.append(f"{key} = {_Beyond(x, bound['max'])} > {bound['max']:g}")
        elif "min" in bound and x < bound["min"]:
            out.append(f"{key} = {_Beyond(x, bound['min'])} < {bound['min']:g}")
    return out


def _Beyond(x: float, bound: float) -> str:
    """x to 3 significant digits, or as many more as tell it from the bound (2.004, not 2)."""
    for digits in range(3, 10):
        text = f"{x:.{digits}g}"
        if float(text) != float(f"{bound:g}"):
            return text
    return repr(x)


def _Missed(row: dict, spec: SweepSpec) -> bool:
    """Whether a point that was not refused at load missed a bound or failed to run."""
    return row.get("exit_code") != 2 and (FailedToRun(row) or bool(Violations(row, spec.bounds)))


def ReportMarkdown(spec: SweepSpec, rows: list[dict], command: str,
                   columns: Sequence[str] = ()) -> str:
    """The study's report: every point with its values, bounded metrics and verdict.

    A point refused at load (exit 2) is listed with the reason; one that ran
    with the bounds it misses.
    """
    bounded = list(spec.bounds)
    extra = [c for c in columns if c not in bounded]
    keys = list(spec.grid) if spec.grid else ["set"]
    out = [f"# {spec.title or 'Sweep'}", "", f"Generated by `{command}`."]
    if spec.description:
        out += ["", spec.description]
    if spec.bounds:
        out += ["", "Bounds: " + ", ".join(
            f"`{k}` " + ", ".join(f"{op} {v}" for op, v in b.items())
            for k, b in spec.bounds.items()) + "."]
    met = sum(1 for r in rows if r.get("exit_code") in (0, 1) and not r.get("error")
              and not Violations(r, spec.bounds))
    refused = sum(1 for r in rows if r.get("exit_code") == 2)
    missed = len(rows) - met - refused
    summary = (f"{len(rows)} points: {met} meet every bound, {refused} refused at load "
               f"(physics: reach, torque, the wrist on a soft wall), {missed} miss a bound or "
               "failed.")
    if spec.causes:
        causes = [r for r in rows if _Missed(r, spec) and r.get("set") in spec.causes]
        stale = [r for r in rows if r.get("exit_code") != 2 and not _Missed(r, spec)
                 and r.get("set") in spec.causes]
        summary += (f" Of the {missed} that miss, {len(causes)} have their cause (and the "
                    f"fix, where one was found) in the verdict, {missed - len(causes)} not")
        summary += (f"; {len(stale)} with a stated cause meet the bounds (the cause is stale)."
                    if stale else ".")
    out += ["", summary, "",
            "| point | " + " | ".join(keys + bounded + extra) + " | verdict |",
            "|---|" + "---|" * (len(keys) + len(bounded) + len(extra) + 1)]
    for r in sorted(rows, key=lambda r: str(r.get("point"))):
        cells = ["" if r.get(k) is None else str(r[k]) for k in keys]
        for k in bounded + extra:
            v = r.get(k)
            x = Finite(v)
            cells.append(f"{x:.2f}" if not math.isnan(x) and not isinstance(v, bool)
                         else ("-" if v in (None, "") else str(v)))
        code = r.get("exit_code")
        if code == 2:
            verdict = f"refused at load: {r.get('error')}"
        elif FailedToRun(r):
            verdict = f"failed to run: {r.get('error')}"
        else:
            missed = Violations(r, spec.bounds)
            verdict = "meets the bounds" if not missed else "misses: " + "; ".join(missed)
        cause = spec.causes.get(r.get("set"))
        if cause and _Missed(r, spec):
            verdict += f". Cause: {cause}"
        elif cause and code != 2:
            verdict += " (its stated cause is stale)"
        out.append(f"| {r.get('point')} | " + " | ".join(cells) + f" | {verdict} |")
    return "\n".join(out) + "\n"
