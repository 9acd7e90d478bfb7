"""``grinding-faults``: the fault matrix on the default scenario, and its table.

Each row is one ``grinding-sim`` run on the sweep engine (grinding.evaluation.studies: its own
process, so a run that dies cannot take the matrix with it) of the default
scenario (``Paper``, at a 1 ms physics step: ``FAULT_PHYSICS``) with one
fault (``grinding.cell.faults``, at its defaults:
the sensor and cell faults at 9 s, while grinding; the camera faults during
the approach, with ``--distance camera``), plus a run without a fault.
Each run lasts long enough to cover the contact and the grinding where its
fault occurs (``MATRIX``; a trip into hold or retract ends it
``safety.stop_after_s`` later). From each run's own ``metrics.json`` and
``log.npz``:

- the peak contact force (the cell's truth) and the longest stretch above
  1.5 x F_final [ms] (the target: none longer than 5 ms);
- whether the supervisor tripped, why, when, how long after the fault's
  onset, and how many control periods after the trip the logged commands
  were the safe ones (the target: within 2 once detectable; the supervisor's
  own detection windows are in ``grinding.control.safety``);
- whether a NaN or inf reached a torque or position command;
- whether the run left ``metrics.json`` and a readable ``log.npz``.

``grinding-faults`` writes ``faults.md`` and ``faults.json`` into ``--out``
(default: a new folder under ``runs/``; the committed table in ``benchmarks/``
is regenerated with ``--out benchmarks``). ``--quick`` runs the ``Short``
scenario from 1 cm in front of the wall with the faults at 2.8 s, for the
tests.
"""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path

import numpy as np

from grinding.cell.faults import FAULT_KINDS, ParseFault
from grinding.config import LoadScenario
from grinding.config.outputs import Outputs
from grinding.evaluation.cells import Cell
from grinding.evaluation.folders import RUN_OUTPUTS
from grinding.evaluation.studies import RunPoints, SweepPoint

# (label, --fault spec or None, simulated duration [s], distance source).
MATRIX = (
    ("none", None, 12.0, "geometric"),
    ("ft_spikes", "ft_spikes", 12.0, "geometric"),
    ("ft_dropout", "ft_dropout", 10.5, "geometric"),
    ("ft_drift", "ft_drift", 16.0, "geometric"),
    ("measurement_nan", "measurement_nan", 10.0, "geometric"),
    ("marker_lost", "marker_lost", 9.5, "camera"),
    ("camera_offset", "camera_offset", 9.5, "camera"),
    ("wall_bump", "wall_bump", 10.5, "geometric"),
    ("wall_hole", "wall_hole", 13.0, "geometric"),
    ("command_delay", "command_delay", 12.0, "geometric"),
    ("spindle_stall", "spindle_stall", 12.0, "geometric"),
)
# The fault runs' physics step. The emulated KUKA impedance loop runs in the
# plant's step, so the arm's reaction to a trip (the retract) reaches the
# contact one step after the command: at the default 2 ms step (one per FRI
# cycle) that is later than on the arm, whose KRC runs its joint loop faster
# than the FRI cycle, and the wall bump's force then stays above 1.5 x
# F_final for 6 ms against the 5 ms bound (4 ms at a 1 ms step). The
# transients are measured at 1 ms.
FAULT_PHYSICS = ("plant.time_step=0.001",)
# What the matrix writes into --runs: a run folder per row, the engine's rows.
FAULT_RUNS = Outputs(files=("results.csv",),
                     folders=tuple((label, RUN_OUTPUTS) for label, *_ in MATRIX))
TRANSIENT_LIMIT_MS = 5.0
LATENCY_LIMIT_PERIODS = 2


def LongestAbove(t: np.ndarray, x: np.ndarray, level: float, period: float) -> float:
    """The longest run of consecutive samples above ``level``, as a duration [s].

    A run of k samples lasts k sample periods (each sample stands for its period).
    """
    above = np.asarray(x, float) > level
    best = run = 0
    for a in above:
        run = run + 1 if a else 0
        best = max(best, run)
    return best * period


def SafeLatency(log: dict, trip_time: float, period: float) -> float:
    """Control periods from a trip into hold or retract to the first safe commands logged.

    The logger samples the commands at t_k before that tick's update, i.e.
    the commands the update at t_k-1 set: the update at the trip tick shows
    one sample later. Safe: zero additive torque (the hold and the retract
    send none). NaN when there is no such trip or no safe sample.
    """
    if not math.isfinite(trip_time):
        return math.nan
    t = np.asarray(log["t"], float)
    tau = np.asarray(log["tau_cmd"], float)
    after = np.flatnonzero((t > trip_time + 1e-9) & np.all(tau == 0.0, axis=1))
    if not after.size:
        return math.nan
    return round((t[after[0]] - trip_time) / period) - 1


def RowFromRun(label: str, spec: str | None, out: Path, code: int, wall_s: float,
               scenario) -> dict:
    """The table's row for one run, from what it left in ``out``."""
    row = {"fault": label, "spec": spec, "exit_code": code, "wall_time_s": wall_s,
           "metrics_written": (out / "metrics.json").is_file()}
    try:
        log = dict(np.load(out / "log.npz"))
        row["log_written"] = bool(log["t"].size)
    except (OSError, ValueError, KeyError):
        log, row["log_written"] = None, False
    metrics = json.loads((out / "metrics.json").read_text()) if row["metrics_written"] else {}
    fault = ParseFault(spec) if spec else None
    onset = fault.start_s if fault is not None and "start_s" in fault.params else math.nan
    period = 1.0 / scenario.control.rate_hz
    row.update({
        "onset_s": onset,
        "contact_force_max_N": _num(metrics.get("contact_force_max_N")),
        "safety_stop": metrics.get("safety_stop"),
        "safety_trips": metrics.get("safety_trips", []),
        "safety_mode_final": metrics.get("safety_mode_final"),
        "commands_finite": metrics.get("commands_finite"),
        "completed": metrics.get("completed"),
        "failure": metrics.get("failure"),
        "sim_time_s": _num(metrics.get("sim_time_s")),
    })
    trips = row["safety_trips"]
    first = trips[0] if trips else None
    row["trip_time_s"] = _num(first["time_s"]) if first else math.nan
    row["trip_after_onset_ms"] = (1000 * (row["trip_time_s"] - onset)
                                  if first and math.isfinite(onset) else math.nan)
    latched = next((tr for tr in trips if tr["mode"] in ("retract", "hold")), None)
    row["above_limit_ms"] = math.nan
    row["safe_latency_periods"] = math.nan
    if log is not None:
        F_max = 1.5 * scenario.task.force_N
        row["above_limit_ms"] = 1000 * LongestAbove(log["t"], log["F_contact"], F_max, period)
        if latched is not None:
            row["safe_latency_periods"] = SafeLatency(log, _num(latched["time_s"]), period)
        row["commands_finite"] = bool(np.all(np.isfinite(log["tau_cmd"]))
                                      and np.all(np.isfinite(log["q_cmd"])))
    return row


def _num(value) -> float:
    return math.nan if value is None else float(value)


def QuickMatrix(labels) -> tuple[str, list[str], tuple]:
    """The --quick variant: Short from 1 cm in front of the wall, faults at 2.8 s."""
    overrides = ["task.start_distance_m=0.01", "task.dwell_s=1.0", *FAULT_PHYSICS]
    rows = []
    for label, spec, _, distance in MATRIX:
        if label not in labels or distance == "camera":
            continue
        if spec and "start_s" in FAULT_KINDS[spec.split(":")[0]].defaults:
            spec = f"{spec}:start_s=2.8"
        rows.append((label, spec, 3.6, distance))
    return "Short", overrides, tuple(rows)


def _FaultSummary(point: SweepPoint, folder: Path, code: int, scenario_name: str,
                  overrides: list[str]) -> dict:
    """The table's row of one fault run, from its folder (on the sweep's worker)."""
    scenario = LoadScenario(name=scenario_name, overrides=list(overrides))
    spec = point.faults[0] if point.faults else None
    row = RowFromRun(point.name, spec, folder, code, math.nan, scenario)
    for key in ("wall_time_s", "exit_code"):  # the sweep's own
        row.pop(key)
    return row


def RunMatrix(rows, scenario_name: str, overrides: list[str], out_dir: Path, jobs: int,
              echo=print, scheduler: str | None = None) -> list[dict]:
    """Runs the rows on the sweep engine (``jobs`` at a time) and returns their table rows.

    Each row is a ``grinding-sim`` run with its fault (grinding.evaluation.studies).
    """
    points = [SweepPoint(label, [], {"fault": label}, distance=distance, duration_s=duration,
                         faults=(spec,) if spec else ())
              for label, spec, duration, distance in rows]
    summary = functools.partial(_FaultSummary, scenario_name=scenario_name,
                                overrides=list(overrides))
    ran = RunPoints(points, out_dir, scenario_name=scenario_name, common_sets=overrides,
                    figures=True, summarize=summary, workers=jobs, scheduler=scheduler,
                    echo=echo)
    for row in ran:
        echo(_EchoLine(row))
    return ran


def _EchoLine(row: dict) -> str:
    return (f"  {row['fault']:16s} peak {Cell(row['contact_force_max_N'])} N, "
            f"above 1.5 F_final {Cell(row['above_limit_ms'], 0)} ms, "
            f"trip {row['safety_stop'] or '-'} ({Cell(row['trip_after_onset_ms'], 0)} ms), "
            f"commands finite {row['commands_finite']}, log {row['log_written']}, "
            f"{row['wall_time_s']:.0f} s")




def Verdicts(rows: list[dict]) -> list[tuple[str, bool]]:
    """The issue's targets, each with whether the matrix meets it."""
    transients = [r["above_limit_ms"] for r in rows]
    latencies = [r["safe_latency_periods"] for r in rows
                 if isinstance(r["safe_latency_periods"], (int, float))
                 and math.isfinite(r["safe_latency_periods"])]
    return [
        (f"no contact force above 1.5 x F_final longer than {TRANSIENT_LIMIT_MS:g} ms",
         all(isinstance(x, float) and math.isfinite(x) and x < TRANSIENT_LIMIT_MS
             for x in transients)),
        ("no NaN or inf reached a torque or position command",
         all(r["commands_finite"] is True for r in rows)),
        (f"safe commands within {LATENCY_LIMIT_PERIODS} control periods of each trip into "
         "hold or retract", all(x <= LATENCY_LIMIT_PERIODS for x in latencies)),
        ("every run left metrics.json and its log",
         all(r["metrics_written"] and r["log_written"] for r in rows)),
    ]


FULL_TIMING = ("The sensor and cell faults start at 9 s (the disc grinding since about "
               "7.8 s); `marker_lost` at 3 s of the approach and `camera_offset` throughout "
               "run on the camera distance (`--distance camera`).")
QUICK_TIMING = ("Quick variant: the disc starts 1 cm in front of the wall; the faults start "
                "at 2.8 s (grinding from about 2.6 s); no camera rows.")


def Markdown(rows: list[dict], scenario_name: str, overrides: list[str], command: str,
             timing: str = FULL_TIMING) -> str:
    """faults.md (``benchmarks/faults.md`` in the repository)."""
    s = LoadScenario(name=scenario_name, overrides=list(overrides))
    out = [
        "# Faults and bad input: the fault matrix", "",
        f"Regenerate with `{command}` (each row is one `grinding-sim --fault` run in its own "
        "process; `grinding/evaluation/fault_matrix.py` documents how each column is "
        "measured).", "",
        f"Scenario `{scenario_name}`" + (f" with `{' '.join(overrides)}`" if overrides else "")
        + f": F_final = {s.task.force_N:g} N, F_max = {s.safety.max_force_ratio:g} x F_final "
        f"= {s.safety.max_force_ratio * s.task.force_N:g} N, control period "
        f"{1000 / s.control.rate_hz:g} ms. " + timing + " Each run lasts long enough to cover "
        "its fault (a trip into hold or retract ends it "
        f"{s.safety.stop_after_s:g} s later).", "",
        "| fault | parameters | peak contact force [N] | longest > 1.5 F_final [ms] | trip "
        "(reason, mode) | trip after onset [ms] | safe commands after trip [periods] | "
        "NaN/inf in commands | metrics + log written | completed |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        trips = "; ".join(f"{t['reason']} -> {t['mode']} at {t['time_s']:.3f} s"
                          for t in r["safety_trips"]) or "none"
        spec = ParseFault(r["spec"]).Describe().partition(":")[2] if r["spec"] else ""
        out.append(
            f"| `{r['fault']}` | {spec} | {Cell(r['contact_force_max_N'])} | "
            f"{Cell(r['above_limit_ms'], 0)} | {trips} | {Cell(r['trip_after_onset_ms'], 0)} | "
            f"{Cell(r['safe_latency_periods'], 0)} | "
            f"{'none' if r['commands_finite'] else 'YES'} | "
            f"{'yes' if r['metrics_written'] and r['log_written'] else 'NO'} | "
            f"{r['completed']} |")
    out += ["", "Targets:", ""]
    for text, ok in Verdicts(rows):
        out.append(f"- {text}: {'met' if ok else 'NOT met'}")
    out += ["", "How to read it: `trip after onset` includes the supervisor's detection "
            "windows (the overforce's median of 3 ticks: 1 period; a frozen F/T: "
            f"{1000 * s.safety.ft_stale_time_s:g} ms; a lost contact: "
            f"{1000 * s.safety.contact_loss_time_s:g} ms; the force off its command: "
            f"{1000 * s.safety.ft_mismatch_time_s:g} ms; the camera's lost marker: "
            f"{1000 * s.camera.max_measurement_age_s:g} ms). `safe commands after trip` counts "
            "control periods from the tick that detects the fault to the first tick whose "
            "commands are the safe ones (0: the same tick). `command_delay` delays the safe "
            "commands too, by its ticks, on their way to the arm. Trips into `stop_approach` "
            "and `reapproach` are recoverable: the path waits, then goes on.", ""]
    return "\n".join(out)
