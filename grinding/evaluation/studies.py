"""Studies of many runs on Dask: ``grinding-sweep``, and the engine the bench and faults share.

A study is a list of points; each point is one ``grinding-sim`` run (its own
process, ``python -m grinding``, so a run that dies takes nothing else with
it) with its ``--set`` overrides and options, writing the usual run outputs
into its own folder. The points run on a Dask ``distributed`` cluster: a
``LocalCluster`` on this machine by default (one worker per point at a
time, no dashboard server on a fixed port: its warnings stay out of the
output), or the scheduler at ``--scheduler ADDRESS`` for a study larger than
one machine (its workers need the project installed, and ``--out`` on a
filesystem they share with the client if the folders are to land in one
place; the rows come back to the client either way).

What the engine guarantees (``RunPoints``):

- As each point finishes, its row (the point's values and settings, every
  scalar of its ``metrics.json``, its exit code and, if it failed, its
  error) is printed and ``results.csv`` is written again, atomically, with
  every finished row, so a study cut short keeps what it finished.
- A point whose worker is lost (killed, its machine gone) is run once more
  on another worker; lost again, it is a row with its error. A worker
  reports each running point every ``HEARTBEAT_PERIOD_S``; a point silent
  for ``heartbeat_timeout_s`` (a hung worker) is treated as lost, and with no
  worker at all for that long the waiting points are rows with that error:
  a study never hangs on its engine.
- A run never outlives its study: a worker's run ends with the worker
  (grinding.config.interrupts.EndWithParent), and an interrupted study
  (Ctrl-C, SIGTERM) sends SIGTERM to every running point's run, which writes
  what it logged, then ends. A retried point waits for its folder's earlier
  run to let go of it (grinding.config.outputs) before running there again.
- ``grinding-sweep SPEC --out DIR --resume`` runs only the points without a
  row: each row carries the spec's hash (``SpecHash``: what the runs depend
  on) and the point's settings, a finished point (exit 0, 1 or 2) is never
  run again nor its folder touched, and a folder of another spec is refused.

Before any point runs the spec is checked whole (``CheckSpecScenarios``):
every grid key and value, and every point, is loaded as a scenario, so a
misspelled field is an error naming it, not a row; a refusal by the run's
own checks (the path's reach, torque, the wrist on a soft wall) stays a row.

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
import hashlib
import itertools
import json
import logging
import math
import os
import re
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from grinding.config import DEFAULT_SCENARIO_FILE, LoadScenario, ScenarioError
from grinding.config.interrupts import PARENT_PID_ENV, NotedInterrupts, RaisePending
from grinding.config.loading import LoadYaml
from grinding.config.outputs import AtomicPath, Holder, WaitForRelease, WriteText

# How often a worker reports a running point [s], and how long a point may be
# silent before it counts as lost [s] (generous: a loaded machine's worker
# still reports every few seconds).
HEARTBEAT_PERIOD_S = 2.0
HEARTBEAT_TIMEOUT_S = 120.0
# A point runs at most this often: once, and once more if its worker is lost.
MAX_RUNS = 2
# How long a point waits for its folder's earlier run (one whose worker was
# lost, writing what it logged) to end [s].
RELEASE_TIMEOUT_S = 120.0
# After SIGTERM, how long a point's run may take to write before it is killed,
# and how long an interrupted study waits for its runs to end [s].
STOP_GRACE_S = 60.0
# The client's look at its points and workers [s].
POLL_S = 0.5
# A refused point's ``refusal`` (exit 2): its scenario loads and the run's
# checks of the path refused it, or its scenario does not load.
PATH_REFUSAL = "path"
SCENARIO_REFUSAL = "scenario"
# The command that runs a point (its options follow).
GRINDING_SIM = (sys.executable, "-m", "grinding")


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


def _RunOverrides(spec: SweepSpec, sets: Sequence[str]) -> list[str]:
    """A point's overrides as its grinding-sim run loads them (the camera as --distance sets it)."""
    camera = "camera.enabled=true" if spec.distance == "camera" else "camera.enabled=false"
    return [camera, *spec.set, *sets]


def CheckSpecScenarios(spec: SweepSpec) -> None:
    """Checks the whole spec before any point runs; ScenarioError names what is wrong.

    The run options (``controller``, ``distance``, ``duration_s``), the base
    scenario (``scenario``, ``scenario_name``, ``set``), then every grid key
    with each of its values alone, then every point, each loaded as its run
    will load it (``LoadScenario``, with its validation): an unknown field, a
    wrong type or an invalid value is refused here, naming the key (and the
    point), not run as a point. The path's own checks (reach, torque, the
    wrist on a soft wall), which grinding-sim makes before it runs, are left
    to the points: such a refusal is a row (exit 2).
    """
    from grinding.control.baselines import CONTROLLER_NAMES

    if spec.controller not in CONTROLLER_NAMES:
        raise ScenarioError(f"sweep spec field 'controller': '{spec.controller}' is none of "
                            f"{', '.join(CONTROLLER_NAMES)}")
    if spec.distance not in ("geometric", "camera"):
        raise ScenarioError(f"sweep spec field 'distance': '{spec.distance}' is neither "
                            "geometric nor camera")
    if spec.duration_s is not None and not (
            isinstance(spec.duration_s, (int, float)) and not isinstance(spec.duration_s, bool)
            and math.isfinite(spec.duration_s) and spec.duration_s > 0):
        raise ScenarioError(f"sweep spec field 'duration_s': must be > 0 seconds or null, got "
                            f"{spec.duration_s!r}")
    for name in ("figures", "replay"):
        if not isinstance(getattr(spec, name), bool):
            raise ScenarioError(f"sweep spec field '{name}': must be true or false")

    def load(sets: Sequence[str], what: str) -> None:
        try:
            LoadScenario(spec.scenario, name=spec.scenario_name,
                         overrides=_RunOverrides(spec, sets))
        except ScenarioError as e:
            raise ScenarioError(f"sweep spec {what}: {e}") from None

    load([], "scenario (scenario, scenario_name, set)")
    for key, values in spec.grid.items():
        for value in values:
            load([f"{key}={_FormatValue(value)}"], f"grid key '{key}' = {_FormatValue(value)}")
    for point in SpecPoints(spec):
        load(point.sets, f"{point.name} ({'; '.join(point.sets) or 'no set'})")


def SpecHash(spec: SweepSpec) -> str:
    """What a spec's runs depend on, hashed (16 hex digits): ``--resume``'s key with the settings.

    The scenario file's text (the project's when ``scenario`` is omitted),
    ``scenario_name``, ``set``, the grid (in order: the points' names follow
    it) or the points, and the run options; not the report's fields
    (``bounds``, ``columns``, ``title``, ``description``, ``causes``).
    """
    path = Path(spec.scenario) if spec.scenario is not None else DEFAULT_SCENARIO_FILE
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError):
        text = None
    data = {"scenario_text": text, "scenario_name": spec.scenario_name, "set": spec.set,
            "grid": [[k, v] for k, v in spec.grid.items()], "points": spec.points,
            "controller": spec.controller, "distance": spec.distance,
            "duration_s": spec.duration_s, "figures": spec.figures, "replay": spec.replay}
    blob = json.dumps(data, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


@dataclass(frozen=True)
class Engine:
    """How a point's run talks to the study on a Dask worker: its heartbeat topic and stop event.

    Attributes:
        topic: The Dask event topic the worker reports the point on
            (``Worker.log_event``; the client subscribes to it).
        stop: The name of the Dask ``Event`` that, once set, asks this
            submission's run to end (SIGTERM to its grinding-sim).
    """

    topic: str
    stop: str


class _Report:
    """A point's reports from its worker: heartbeats, and whether the study asks it to stop.

    Off a Dask worker (RunPoint called directly) both are no-ops.
    """

    def __init__(self, engine: Engine | None, point: str):
        self._engine, self._point, self._worker = engine, point, None
        self._token = uuid.uuid4().hex
        if engine is not None:
            try:
                from distributed import get_worker

                self._worker = get_worker()
            except (ImportError, ValueError):  # not on a worker
                self._worker = None

    def Beat(self, kind: str = "beat") -> None:
        """Reports the point alive (``kind`` "start" once, when it begins on this worker)."""
        if self._worker is not None:
            self._worker.log_event(self._engine.topic, {
                "point": self._point, "kind": kind, "worker": self._worker.address,
                "run": self._token})

    def HasStopped(self) -> bool:
        """Whether the study asked this submission to stop."""
        if self._worker is None:
            return False
        try:
            from distributed import Event

            return Event(self._engine.stop).is_set()
        except Exception:  # noqa: BLE001 (no scheduler to ask: the worker's end ends the run)
            return False


def RunPoint(point: SweepPoint, out_dir: str, scenario_name: str, scenario: str | None,
             common_sets: Sequence[str], figures: bool, replay: bool,
             summarize: Callable[[SweepPoint, Path, int], dict] | None = None,
             engine: Engine | None = None) -> dict:
    """Runs one point as ``python -m grinding`` and returns its row.

    A top-level function: it runs on a Dask worker. The run goes into
    ``out_dir/NAME`` with ``--overwrite`` (a point is run only while it has
    no row: what its folder holds is an unfinished attempt's), once nobody
    holds that folder any more (an earlier attempt's run whose worker was
    lost, still writing: ``RELEASE_TIMEOUT_S``). While it runs the worker
    reports it every ``HEARTBEAT_PERIOD_S`` (``engine``) and sends SIGTERM to
    the run if the study asks it to stop. The run is in its own session (a
    terminal's Ctrl-C reaches the study, which stops each run once) and ends
    itself if this worker's process dies (grinding.config.interrupts).

    The row holds the point's name and values, ``settings`` (its overrides,
    joined by "; "), ``exit_code`` (grinding-sim's: 0 completed, 1 not, 2
    refused, and then ``refusal``: :func:`_RefusalKind`; -1 not run),
    ``error`` (the last stderr line of a run that did not exit 0 or 1, or why
    it did not run), ``wall_time_s``, and the scalars of its ``metrics.json``;
    ``summarize(point, folder, exit_code)``, if given, adds its own entries
    (computed on the worker, beside the run's files).
    """
    folder = Path(out_dir) / point.name
    argv = [*GRINDING_SIM, "--scenario-name", scenario_name, "--out", str(folder), "--overwrite",
            "--quiet", "--controller", point.controller, "--distance", point.distance]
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
    row = {"point": point.name, **point.values, "settings": "; ".join(point.sets)}
    report = _Report(engine, point.name)
    report.Beat("start")
    start = time.perf_counter()
    if not WaitForRelease(folder, RELEASE_TIMEOUT_S, on_wait=report.Beat):
        code, stderr = -1, f"not run: {folder} is still held by {Holder(folder)}"
    elif report.HasStopped():
        code, stderr = -1, "not run: the study was stopped"
    else:
        code, stderr = _RunChild(argv, report)
    row["wall_time_s"] = time.perf_counter() - start
    row["exit_code"] = code
    if code == 2:
        row["refusal"] = _RefusalKind(scenario, scenario_name, point, common_sets)
    lines = [line for line in stderr.splitlines() if line.strip()]
    metrics_file = folder / "metrics.json"
    # Exit 1 is "ran, did not complete" only with a metrics.json beside it: a
    # Python that dies on start (a traceback, a broken venv) exits 1 too.
    ran = code in (0, 1) and metrics_file.is_file()
    row["error"] = None if ran else (lines[-1] if lines else f"exit code {code}, no metrics.json")
    if not ran and lines and code != -1:
        folder.mkdir(parents=True, exist_ok=True)
        WriteText(folder / "stderr.txt", stderr)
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


def _RefusalKind(scenario: str | None, scenario_name: str, point: SweepPoint,
                 common_sets: Sequence[str]) -> str:
    """Why grinding-sim refused a point (exit 2): its scenario does not load
    (:data:`SCENARIO_REFUSAL`), or it loads and the run's own checks refused it
    (:data:`PATH_REFUSAL`: the path's reach, torque, the wrist on a soft wall)."""
    camera = "camera.enabled=true" if point.distance == "camera" else "camera.enabled=false"
    try:
        LoadScenario(scenario, name=scenario_name, overrides=[camera, *common_sets, *point.sets])
    except ScenarioError:
        return SCENARIO_REFUSAL
    return PATH_REFUSAL


def _RunChild(argv: list[str], report: _Report) -> tuple[int, str]:
    """Runs a point's grinding-sim to its end: (exit code, stderr); SIGTERM when asked to stop."""
    env = {**os.environ, PARENT_PID_ENV: str(os.getpid())}
    try:
        child = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                 text=True, env=env, start_new_session=True)
    except OSError as e:
        return -1, f"cannot start grinding-sim: {e}"
    stopping = None  # when SIGTERM was sent
    try:
        while True:
            try:
                _, stderr = child.communicate(timeout=HEARTBEAT_PERIOD_S)
                return child.returncode, stderr
            except subprocess.TimeoutExpired:
                report.Beat()
                if stopping is None and report.HasStopped():
                    child.terminate()
                    stopping = time.monotonic()
                elif stopping is not None and time.monotonic() - stopping > STOP_GRACE_S:
                    child.kill()
    except BaseException:  # an interrupt of this thread (RunPoint called by hand): end the run
        if child.poll() is None:
            child.terminate()
            try:
                child.wait(STOP_GRACE_S)
            except subprocess.TimeoutExpired:
                child.kill()
        raise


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
    """Writes the rows (sorted by point) with the union of their keys as columns, atomically."""
    rows = sorted(rows, key=lambda r: str(r.get("point", "")))
    columns: list[str] = []
    for row in rows:
        for key in row:
            if key not in columns:
                columns.append(key)
    with AtomicPath(path) as tmp, tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in columns})


def MakeClient(scheduler: str | None = None, workers: int | None = None):
    """A Dask client: on the scheduler at ``scheduler``, or on a new LocalCluster.

    The local cluster's workers are threads of this process (each point runs
    in its own ``grinding-sim`` process anyway), ``workers`` of them
    (default: this machine's CPU count). Its dashboard server listens on a
    free port of 127.0.0.1 (Dask's fixed default, 8787, warns when taken)
    and its logs below errors are silenced: the study prints its own lines.

    Raises:
        ScenarioError: The scheduler cannot be reached (within 10 s).
    """
    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as e:
            raise ScenarioError(f"--scheduler {scheduler}: cannot connect: "
                                f"{str(e).splitlines()[0] if str(e) else type(e).__name__}"
                                ) from None
    n = workers if workers is not None else (os.cpu_count() or 1)
    cluster = LocalCluster(n_workers=1, threads_per_worker=max(1, n), processes=False,
                           dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
    return Client(cluster)


def CloseClient(client) -> None:
    """Closes a client from MakeClient, and its local cluster if it made one."""
    cluster = client.cluster
    client.close()
    if cluster is not None:
        cluster.close()


class _Reports:
    """What the client hears from the workers about each point's runs (thread-safe).

    A worker's report arrives on the client's event loop thread
    (``Client.subscribe_topic``); the study's loop reads them.
    """

    def __init__(self):
        self._lock = threading.Lock()
        self._runs: dict[str, list[tuple[str, str]]] = {}  # point -> [(run token, worker)]
        self._point_beat: dict[str, float] = {}  # point -> monotonic time of its last report
        self._worker_beat: dict[str, float] = {}  # worker -> the same, any point's

    def OnEvent(self, event) -> None:
        _, msg = event
        if not isinstance(msg, dict) or "point" not in msg:
            return
        now = time.monotonic()
        with self._lock:
            runs = self._runs.setdefault(msg["point"], [])
            if not any(token == msg.get("run") for token, _ in runs):
                runs.append((msg.get("run"), msg.get("worker")))
            self._point_beat[msg["point"]] = now
            self._worker_beat[msg.get("worker")] = now

    def Runs(self, point: str) -> list[tuple[str, str]]:
        """The point's runs so far, (token, worker) in the order they began."""
        with self._lock:
            return list(self._runs.get(point, ()))

    def PointBeat(self, point: str) -> float | None:
        with self._lock:
            return self._point_beat.get(point)

    def WorkerBeat(self, worker: str) -> float | None:
        with self._lock:
            return self._worker_beat.get(worker)


@dataclass
class _Attempt:
    """A point's submission: its future, its stop event, and what the client saw of it."""

    point: SweepPoint
    future: object
    stop: str
    runs_before: int  # the point's runs when it was submitted
    lost: list = field(default_factory=list)  # workers lost while running it
    assigned: tuple[str, float] | None = None  # (worker, since) before it began


def RunPoints(points: Sequence[SweepPoint], out_dir: Path, *, scenario_name: str,
              scenario: str | None = None, common_sets: Sequence[str] = (),
              figures: bool = False, replay: bool = False, summarize=None,
              scheduler: str | None = None, workers: int | None = None,
              csv_path: Path | None = None, echo: Callable[[str], None] | None = print,
              client=None, finished: Sequence[dict] = (), tag: dict | None = None,
              heartbeat_timeout_s: float = HEARTBEAT_TIMEOUT_S) -> list[dict]:
    """Runs the points on Dask and returns every row (``finished`` too) in point order.

    Rows are echoed as they finish and ``csv_path`` (default
    ``out_dir/results.csv``; False: none) is rewritten after each, atomically,
    with ``finished`` (rows of an earlier, resumed run of the study) and the
    new rows. ``tag`` is added to every new row.

    The engine's failures, each run at most ``MAX_RUNS`` times in all (the
    scheduler's own reruns after a lost worker included), then a row with
    the error (exit code -1):

    - a point whose worker leaves the cluster: the scheduler runs it again
      elsewhere, or gives it up (Dask's ``KilledWorker``) and it is
      submitted again, away from that worker;
    - a running point without a report for ``heartbeat_timeout_s`` (a hung
      worker, which the scheduler still counts), and a point given to a
      worker that neither began it nor reported anything for that long:
      submitted again away from that worker (its run, if it wakes up, is
      asked to stop);
    - no worker at all for that long: every waiting point.

    On KeyboardInterrupt (SIGTERM as grinding.config.interrupts.Terminated
    too) every running point's run is sent SIGTERM and given
    ``STOP_GRACE_S`` to write and end, the CSV keeps the finished rows, and
    the interrupt goes on.

    Args:
        client: A Dask client to use (and leave open); default one from
            :func:`MakeClient` (``scheduler``, ``workers``), closed at the end.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    names = [p.name for p in points] + [str(r.get("point")) for r in finished]
    if len(set(names)) != len(names):
        raise ValueError("every sweep point needs its own name")
    own = client is None
    client = MakeClient(scheduler, workers) if own else client
    study = _Study(client, out_dir, (scenario_name, scenario, list(common_sets), figures,
                                     replay, summarize),
                   echo=echo, csv_file=out_dir / "results.csv" if csv_path is None else csv_path,
                   tag=tag, total=len(points) + len(finished), finished=finished,
                   heartbeat_timeout_s=heartbeat_timeout_s)
    client.subscribe_topic(study.topic, study.reports.OnEvent)
    try:
        for point in points:
            study.Submit(point)
        try:
            study.Wait()
        except KeyboardInterrupt:
            study.Stop()
            raise
    finally:
        try:
            client.unsubscribe_topic(study.topic)
        finally:
            if own:
                CloseClient(client)
    # The points' order (the finished rows of a resumed study after them).
    return [study.rows[name] for name in names if name in study.rows]


class _Study:
    """The client's side of one :func:`RunPoints`: its points' attempts, their rows so far,
    and the workers each point is to avoid."""

    def __init__(self, client, out_dir: Path, run_args: tuple, *,
                 echo: Callable[[str], None] | None, csv_file, tag: dict | None, total: int,
                 finished: Sequence[dict], heartbeat_timeout_s: float):
        self.client = client
        self.out_dir = out_dir
        self.run_args = run_args  # RunPoint's arguments between out_dir and the Engine
        self.echo = echo
        self.csv_file = csv_file
        self.tag = tag or {}
        self.total = total
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.id = uuid.uuid4().hex[:12]
        self.topic = f"grinding-sweep-{self.id}"
        self.reports = _Reports()
        self.rows: dict[str, dict] = {str(r["point"]): r for r in finished}
        self.attempts: list[_Attempt] = []
        self.submissions: dict[str, int] = {}
        self.avoided: dict[str, set[str]] = {}
        self.serial = itertools.count()

    def Submit(self, point: SweepPoint) -> None:
        """Submits a run of the point, away from the workers it avoids (if any other lives)."""
        stop = f"{self.topic}-stop-{next(self.serial)}"
        avoid = self.avoided.get(point.name, set())
        live = [w for w in self.client.scheduler_info(n_workers=-1).get("workers", {})
                if w not in avoid]
        options = dict(workers=live, allow_other_workers=False) if avoid and live else {}
        future = self.client.submit(
            RunPoint, point, str(self.out_dir), *self.run_args, Engine(self.topic, stop),
            pure=False, retries=0, key=f"{point.name}-{self.id}-{uuid.uuid4().hex[:8]}",
            **options)
        self.submissions[point.name] = self.submissions.get(point.name, 0) + 1
        self.attempts.append(_Attempt(point, future, stop, len(self.reports.Runs(point.name))))

    def Record(self, row: dict, point: SweepPoint) -> None:
        """Keeps the point's row (tagged), echoes it and writes the CSV again."""
        row = {**row, **self.tag}
        self.rows[point.name] = row
        if self.echo is not None:
            self.echo(_Line(row, len(self.rows), self.total, point.values))
        if self.csv_file:
            WriteResultsCsv(self.csv_file, list(self.rows.values()))

    def Again(self, attempt: _Attempt, why: str, worker: str | None) -> None:
        """Gives the attempt up: the point runs again away from ``worker``, or is a row."""
        from dask.distributed import Event

        self.attempts.remove(attempt)
        point = attempt.point
        Event(attempt.stop, client=self.client).set()  # its run, if it lives after all, ends
        attempt.future.cancel()
        if worker:
            self.avoided.setdefault(point.name, set()).add(worker)
        ran = self.reports.Runs(point.name)
        if len(ran) < MAX_RUNS and self.submissions[point.name] < MAX_RUNS:
            if self.echo is not None:
                self.echo(f"{point.name}: {why}; running it again on another worker")
            self.Submit(point)
            return
        seen = f" (on {', '.join(w for _, w in ran)})" if ran else ""
        self.Record({"point": point.name, **point.values, "settings": "; ".join(point.sets),
                     "exit_code": -1, "error": f"{why}, after {len(ran)} runs{seen}"}, point)

    def Wait(self) -> None:
        """Looks at the points every ``POLL_S`` until each has its row."""
        no_worker_since = None
        with NotedInterrupts():
            while self.attempts:
                time.sleep(POLL_S)
                RaisePending()  # an interrupt a destructor swallowed
                now = time.monotonic()
                live = set(self.client.scheduler_info(n_workers=-1).get("workers", {}))
                no_worker_since = None if live else (no_worker_since or now)
                waiting = any(len(self.reports.Runs(a.point.name)) == a.runs_before
                              for a in self.attempts)
                assigned = ({key: w for w, keys in self.client.processing().items()
                             for key in keys} if waiting else {})
                self.Look(now, live, assigned, no_worker_since)

    def Stop(self) -> None:
        """Sends SIGTERM to each running point's run and waits ``STOP_GRACE_S`` for them."""
        from dask.distributed import Event

        for attempt in self.attempts:
            Event(attempt.stop, client=self.client).set()
        _AwaitQuietly([a.future for a in self.attempts], STOP_GRACE_S)
        for attempt in self.attempts:
            attempt.future.cancel()

    def Look(self, now: float, live: set[str], assigned: dict[str, str],
             no_worker_since: float | None) -> None:
        """One look at every attempt: record, run again or leave it."""
        for attempt in list(self.attempts):
            began = self.reports.Runs(attempt.point.name)[attempt.runs_before:]
            worker = began[-1][1] if began else None
            if attempt.future.done():
                self._LookDone(attempt, worker)
            elif worker is None:
                self._LookNotBegun(attempt, now, assigned, no_worker_since)
            else:
                self._LookRunning(attempt, now, live, worker)

    def _LookDone(self, attempt: _Attempt, worker: str | None) -> None:
        """A finished attempt: its row, or (the scheduler gave the point up) a run again."""
        try:
            row = attempt.future.result()
        except Exception as e:  # noqa: BLE001 (the scheduler gave the point up)
            self.Again(attempt, f"its worker was lost ({type(e).__name__})", worker)
        else:
            self.attempts.remove(attempt)
            self.Record(row, attempt.point)

    def _LookNotBegun(self, attempt: _Attempt, now: float, assigned: dict[str, str],
                      no_worker_since: float | None) -> None:
        """An attempt not begun: given to a worker that must begin it or report in time, or
        waiting for a worker that must come in time."""
        timeout_s = self.heartbeat_timeout_s
        given = assigned.get(attempt.future.key)
        if given is not None and (attempt.assigned is None or attempt.assigned[0] != given):
            attempt.assigned = (given, now)
        if given is not None:
            heard = max(attempt.assigned[1], self.reports.WorkerBeat(given) or -math.inf)
            if now - heard > timeout_s:
                self.Again(attempt, f"its worker {given} did not begin it nor report for "
                                    f"{timeout_s:g} s", given)
        elif no_worker_since is not None and now - no_worker_since > timeout_s:
            self.Again(attempt, f"no worker to run it for {timeout_s:g} s", None)

    def _LookRunning(self, attempt: _Attempt, now: float, live: set[str], worker: str) -> None:
        """A running attempt: its worker lost (run again or a row), or silent too long."""
        point = attempt.point
        if worker not in live and worker not in attempt.lost:
            attempt.lost.append(worker)
            if len(self.reports.Runs(point.name)) >= MAX_RUNS:  # its last run: a row
                self.Again(attempt, f"its worker {worker} was lost", worker)
                return
            if self.echo is not None:  # the scheduler runs it again, or gives it up
                self.echo(f"{point.name}: its worker {worker} was lost; the scheduler runs it "
                          "again on another worker")
        if len(self.reports.Runs(point.name)) > MAX_RUNS:  # the scheduler's third run
            self.Again(attempt, "its workers were lost", worker)
            return
        beat = self.reports.PointBeat(point.name)
        if beat is not None and now - beat > self.heartbeat_timeout_s:
            self.Again(attempt, f"no report of it from its worker {worker} for "
                                f"{self.heartbeat_timeout_s:g} s", worker)


def _AwaitQuietly(futures: list, timeout_s: float) -> None:
    """Waits for the futures (ended, failed or cancelled) up to ``timeout_s``; a second
    interrupt ends the wait."""
    from dask.distributed import wait

    if not futures:
        return
    try:
        wait(futures, timeout=timeout_s)
    except (TimeoutError, KeyboardInterrupt):
        pass
    except Exception:  # noqa: BLE001 (a future that failed: its point is not recorded)
        pass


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
            workers: int | None = None, echo=print, client=None, resume: bool = False,
            heartbeat_timeout_s: float = HEARTBEAT_TIMEOUT_S) -> list[dict]:
    """Runs a ``grinding-sweep`` spec into ``out_dir`` (its points, results.csv, spec.yaml).

    ``spec.yaml`` records the spec and its hash (:func:`SpecHash`); every row
    carries the hash as ``spec_hash``. With ``resume`` only the points
    without a finished row run (:func:`ResumedRows`).

    Raises:
        ScenarioError: ``resume`` into a folder of another spec.
    """
    points = SpecPoints(spec)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    digest = SpecHash(spec)
    finished = ResumedRows(spec, out_dir, digest, points) if resume else {}
    WriteText(out_dir / "spec.yaml", f"# spec_hash: {digest} (grinding-sweep --resume checks it)\n"
              + yaml.safe_dump({k: getattr(spec, k) for k in SweepSpec.__dataclass_fields__},
                               sort_keys=False))
    if resume and echo is not None:
        echo(f"resuming: {len(finished)} of {len(points)} points have their rows; "
             f"running {len(points) - len(finished)}")
    return RunPoints([p for p in points if p.name not in finished], out_dir,
                     scenario_name=spec.scenario_name, scenario=spec.scenario,
                     common_sets=spec.set, figures=spec.figures, replay=spec.replay,
                     scheduler=scheduler, workers=workers, echo=echo, client=client,
                     finished=list(finished.values()), tag={"spec_hash": digest},
                     heartbeat_timeout_s=heartbeat_timeout_s)


_SPEC_HASH = re.compile(r"^# spec_hash: ([0-9a-f]+)", re.M)


def ResumedRows(spec: SweepSpec, out_dir: Path, digest: str,
                points: Sequence[SweepPoint]) -> dict[str, dict]:
    """The finished rows of an interrupted study in ``out_dir``, by point name.

    A row is finished if it is of this spec (``spec_hash``) and
    :func:`ReusableRows` keeps it (the point's settings, and it ran or was
    refused).

    Raises:
        ScenarioError: ``out_dir`` holds another spec's study (its spec.yaml's
            hash, or a row's, differs), or a results.csv without hashes.
    """
    recorded = out_dir / "spec.yaml"
    if recorded.is_file():
        found = _SPEC_HASH.search(recorded.read_text(errors="replace"))
        if found is None or found.group(1) != digest:
            raise ScenarioError(
                f"--resume: {out_dir} holds another spec's study (spec.yaml's hash "
                f"{found.group(1) if found else 'missing'}, this spec's {digest}); resume it "
                "with the spec it was started with, or pass --overwrite to start again")
    csv_file = out_dir / "results.csv"
    rows = ReadResultsCsv(csv_file) if csv_file.is_file() else []
    for row in rows:
        if row.get("spec_hash") != digest:
            raise ScenarioError(
                f"--resume: {csv_file} holds rows of another spec (spec_hash "
                f"{row.get('spec_hash') or 'missing'}, this spec's {digest}); pass --overwrite "
                "to start again, or another --out")
    return ReusableRows(rows, points)


def ReusableRows(rows: Sequence[dict], points: Sequence[SweepPoint]) -> dict[str, dict]:
    """The rows a resumed study keeps instead of running their points again, by point name.

    A row is kept if it is one of ``points`` (its ``point``), with that point's
    settings (its ``--set`` overrides, as the row's ``settings`` records them),
    and the point ran or was refused (not :func:`FailedToRun`: a point whose
    workers were lost runs again). Of two rows of a point the later is kept.
    Used by :func:`ResumedRows` (``grinding-sweep --resume``) and the impact
    study's resume (grinding.evaluation.impact_study.FinishedRows).
    """
    settings = {p.name: "; ".join(p.sets) for p in points}
    kept = {}
    for row in rows:
        name = str(row.get("point"))
        if (name in settings and str(row.get("settings") or "") == settings[name]
                and not FailedToRun(row)):
            kept[name] = row
    return kept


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


def _WasMissed(row: dict, spec: SweepSpec) -> bool:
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
    refused = [r for r in rows if r.get("exit_code") == 2]
    missed = len(rows) - met - len(refused)
    kinds = [sum(1 for r in refused if r.get("refusal") == kind)
             for kind in (PATH_REFUSAL, SCENARIO_REFUSAL)]
    unsorted = len(refused) - sum(kinds)
    refusals = []
    if kinds[0] or not refused:
        refusals.append(f"{kinds[0]} refused at load by the path's checks (reach, joint limits, "
                        "torque, the wrist on a soft wall)")
    if kinds[1]:
        refusals.append(f"{kinds[1]} refused as invalid scenarios (a field or value)")
    if unsorted:
        refusals.append(f"{unsorted} refused at load")
    summary = (f"{len(rows)} points: {met} meet every bound, {', '.join(refusals)}, {missed} "
               "miss a bound or failed.")
    if spec.causes:
        causes = [r for r in rows if _WasMissed(r, spec) and r.get("set") in spec.causes]
        stale = [r for r in rows if r.get("exit_code") != 2 and not _WasMissed(r, spec)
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
        if code == 2 and r.get("refusal") == SCENARIO_REFUSAL:
            verdict = f"invalid scenario: {r.get('error')}"
        elif code == 2:
            verdict = f"refused at load: {r.get('error')}"
        elif FailedToRun(r):
            verdict = f"failed to run: {r.get('error')}"
        else:
            missed = Violations(r, spec.bounds)
            verdict = "meets the bounds" if not missed else "misses: " + "; ".join(missed)
        cause = spec.causes.get(r.get("set"))
        if cause and _WasMissed(r, spec):
            verdict += f". Cause: {cause}"
        elif cause and code != 2:
            verdict += " (its stated cause is stale)"
        out.append(f"| {r.get('point')} | " + " | ".join(cells) + f" | {verdict} |")
    return "\n".join(out) + "\n"
