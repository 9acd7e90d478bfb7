"""Soak run: the Paper path ground back and forth for half an hour against a free-running KRC.

    .venv/bin/python benchmarks/soak.py          # 30 min (in real time): rewrites soak.md, .json
    .venv/bin/python benchmarks/soak.py --minutes 2 --window-minutes 0.5   # a short measurement
    .venv/bin/python benchmarks/soak.py --smoke  # a few seconds (CI): into a temporary folder
    .venv/bin/python benchmarks/soak.py --render benchmarks/soak.json   # the report again

The free-running chain (``grinding.diagrams.free_running``: the controller in
this process, the FRI bridge and the simulated KRC in processes of their
own; the KRC cycles on the wall clock, so the run lasts as long as it
simulates) runs the ``Paper`` scenario (camera off, sensor noise on) with its
path repeated back and forth (``grinding.config.RepeatPath``, as
``grinding-sim --repeat N``) until it lasts ``--minutes`` of simulated time.
Every LCM message the controller's bus carries is recorded to
``DIR/lcm.log``; the controller's and the KRC's signal logs are spooled to
``DIR/.signals`` as the run goes (``grinding.hardware.signal_spool``); the
garbage collector is frozen around each process's loop (``FrozenGc``). An
operator re-arms the bridge ``REARM_AFTER_S`` after each hold
(``RearmingOperator``, as in ``hardware_latency.py``), and the controller's
supervisor records its trips without acting on them (``safety.enabled:
false``), so that neither a hold nor a trip ends the soak of the chain; the
holds, re-arms and trips are counted.

Measured, per window of ``--window-minutes`` simulated minutes: each
process's resident memory, the controller's tracked Python objects and open
file descriptors at the window's end, the controller tick's, the bridge
reply's and the KRC round trip's p50 / p99 / max, the KRC's misses and
overruns (cycles it started late itself), the bridge's stale answers, the
controller's garbage-collector pauses, and, from the spooled logs after the
run, the force error (filtered normal force - F_d while grinding) and the
in-plane path error. Per simulated minute: the LCM log's size. At the end:
the messages on each channel (the bridge's statuses and wrenches, the
controller's commands) as published, as the recorder handled them and as in
lcm.log, and the bridge's statistics. Flat means within 10 % ((max - min) /
median over the windows). The children report every second, so a window's
edges are within a second of its nominal ones.

Writes ``benchmarks/soak.json`` (every number) and ``benchmarks/soak.md``
(the report) unless told otherwise (``--smoke``: a temporary folder). Asserts
nothing. The regeneration (the first command) takes the 30 minutes it
simulates, plus a few for the analysis, on a quiet machine.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from grinding.config import LoadScenario, RepeatPath
from grinding.config.outputs import WriteText
from grinding.control.trajectory import MakePath
from grinding.diagrams.free_running import (
    DescribePlacement,
    FreeRunningLoopback,
    RearmingOperator,
    RssMb,
)
from grinding.evaluation.metrics import ComputeMetrics, SafetyMetrics, StrictJson
from grinding.evaluation.run import MakeLog
from grinding.hardware.latency import GcPauses, LatencyHistogram
from grinding.hardware.lcm_log import ReadLcmLog, StartRunRecording

HERE = Path(__file__).resolve().parent
REGENERATE = ".venv/bin/python benchmarks/soak.py"


def OpenFiles() -> int:
    """Open file descriptors of the process (Linux /proc)."""
    try:
        return len(os.listdir("/proc/self/fd"))
    except OSError:
        return -1


def _Summary(h: LatencyHistogram) -> dict:
    s = h.Summary()
    return {"count": s["count"], "p50_s": s["p50_s"], "p99_s": s["p99_s"], "max_s": s["max_s"]}


def _Latest(reports: list[dict], key: str, default=None):
    return reports[-1][key] if reports else default


def _Since(now: LatencyHistogram | None, then: LatencyHistogram | None) -> dict:
    if now is None:
        return _Summary(LatencyHistogram())
    return _Summary(now if then is None else now.Since(then))


REARM_AFTER_S = 0.2  # the operator's re-arm after a hold, as in hardware_latency.py


def Run(minutes: float, window_minutes: float, out: Path) -> dict:
    """Runs the soak; returns every figure."""
    base = LoadScenario(name="Paper", overrides=["camera.enabled=false",
                                                 "safety.enabled=false"])
    first = MakePath(base).duration
    one_pass = MakePath(RepeatPath(base, 2)).duration - first  # each way as long
    passes = max(1, 1 + math.ceil((60.0 * minutes - first) / one_pass))
    scenario = RepeatPath(base, passes) if passes > 1 else base
    out.mkdir(parents=True, exist_ok=True)
    chain = FreeRunningLoopback(scenario, duration_s=60.0 * minutes, spool_dir=out / ".signals")
    recorder = StartRunRecording(chain.lcm, out, chain.scenario)
    gc_pauses = GcPauses()
    windows: list[dict] = []
    minutes_log: list[dict] = []
    runner = chain.runner
    state = {"tick": runner.tick.Copy(), "reply": None, "trip": None, "wall": None,
             "log_bytes": 0, "minute": 1, "window": 1, "misses": 0, "overruns": 0,
             "stale": 0}

    operator = RearmingOperator(REARM_AFTER_S)

    def on_tick(chain) -> None:
        operator(chain)
        t = runner.time_s
        if state["wall"] is None:
            state["wall"] = time.perf_counter()
            gc_pauses.Take()  # from the run's start on: not the set-up's
        if t >= 60.0 * state["minute"]:
            size = recorder.path.stat().st_size
            minutes_log.append({"minute": state["minute"], "log_bytes": size - state["log_bytes"],
                                "messages": recorder.count})
            state["log_bytes"] = size
            state["minute"] += 1
        if t < 60.0 * window_minutes * state["window"]:
            return
        now = time.perf_counter()
        krc, bridge = chain.krc.stats, chain.bridge.stats
        reply, trip = _Latest(bridge, "latency"), _Latest(krc, "round_trip")
        summary = _Latest(bridge, "summary", {})
        misses, overruns = _Latest(krc, "misses", 0), _Latest(krc, "overruns", 0)
        stale = summary.get("stale", 0)
        windows.append({
            "window": state["window"], "end_s": t, "wall_s": now - state["wall"],
            "rss_mb": {"controller": RssMb(), "bridge": _Latest(bridge, "rss_mb", math.nan),
                       "krc": _Latest(krc, "rss_mb", math.nan)},
            "python_objects": len(gc.get_objects()) + gc.get_freeze_count(),
            "open_files": OpenFiles(),
            "tick": _Summary(runner.tick.Since(state["tick"])),
            "bridge_reply": _Since(reply, state["reply"]),
            "krc_round_trip": _Since(trip, state["trip"]),
            "krc_misses": misses - state["misses"], "krc_overruns": overruns - state["overruns"],
            "bridge_stale": stale - state["stale"],
            "gc": gc_pauses.Take(), "bridge_state": _Latest(bridge, "state", "?"),
            "load_average": os.getloadavg()[0], "bridge_holds": summary.get("holds", 0),
        })
        state.update(tick=runner.tick.Copy(), reply=reply, trip=trip, wall=now, misses=misses,
                     overruns=overruns, stale=stale, window=state["window"] + 1)
        w = windows[-1]
        print(f"window {w['window']}: {t / 60:.1f} min simulated, RSS "
              f"{w['rss_mb']['controller']:.0f} MB, tick p99 {w['tick']['p99_s'] * 1e3:.2f} ms, "
              f"misses {w['krc_misses']}, stale {w['bridge_stale']}", file=sys.stderr, flush=True)

    wall_start = time.perf_counter()
    try:
        failure, wall = chain.Run(on_tick)
        gc_pauses.Close()
        recorder.Close()
        rss_end_of_run = RssMb()
        truth, t_krc, _ = chain.KrcLog()
        signals, t_ctrl = runner.Log(mmap=True)
        safety = SafetyMetrics({"safety_status": signals["safety_status"]})
    finally:
        chain.Close()
    # The force and path errors per window, from the logs (a window at a time).
    path = runner.loop.path
    grinding_start = path.segment_start_times[1]
    offset = (runner.start_utime or 0) / 1e6
    keep = t_krc >= (t_ctrl[0] + offset - 1e-9 if t_ctrl.size else 0.0)
    truth, t_krc = {k: v[keep] for k, v in truth.items()}, t_krc[keep]
    n = min(t_krc.size, t_ctrl.size)
    aligned = bool(n) and np.allclose(t_krc[:n:997], t_ctrl[:n:997] + offset, atol=1e-9)
    for w in windows:
        i0 = int(np.searchsorted(t_ctrl[:n], w["end_s"] - 60.0 * window_minutes - 1e-9))
        i1 = int(np.searchsorted(t_ctrl[:n], w["end_s"] - 1e-9))
        raw = {k: np.array(v[i0:i1]) for k, v in signals.items()}
        raw.update({k: np.array(v[i0:i1]) for k, v in truth.items()})
        log = MakeLog(raw, np.array(t_ctrl[i0:i1]), chain.scenario)
        m = ComputeMetrics(log, chain.scenario.task.ramp_time_s, grinding_start, path.duration,
                           chain.scenario.transition.D_initial_m)
        w.update({key: m[key] for key in ("grinding_samples", "force_error_rms_N",
                                          "force_error_max_N", "path_error_rms_mm",
                                          "path_error_max_mm", "contact_force_min_grinding_N")})
        del raw, log
    # Every message accounted for: published, handled by the recorder, in the file.
    h = chain.scenario.hardware
    bridge, krc = chain.bridge.final, chain.krc.final
    stats = bridge["summary"]
    published = {**stats["published"], h.command_channel: runner.commands}
    in_file: dict[str, int] = {}
    for _, channel, _ in ReadLcmLog(recorder.path):
        in_file[channel] = in_file.get(channel, 0) + 1
    channels = sorted(set(published) | set(recorder.counts) | set(in_file))
    accounting = {c: {"published": published.get(c, 0), "recorded": recorder.counts.get(c, 0),
                      "in_lcm_log": in_file.get(c, 0)} for c in channels}
    spool = out / ".signals"
    return {
        "scenario": "Paper", "passes": passes, "path_duration_s": path.duration,
        "sim_time_s": krc["time_s"], "wall_time_s": time.perf_counter() - wall_start,
        "chain_wall_time_s": wall, "realtime_factor": krc["time_s"] / wall,
        "fri_cycle_s": h.fri_cycle_s, "control_rate_hz": chain.scenario.control.rate_hz,
        "window_minutes": window_minutes, "failure": failure,
        "stopped_by_safety": runner.monitor.stopped_by_safety,
        "safety_stop": safety["safety_stop"], "safety_trip_time_s": safety["safety_trip_time_s"],
        "safety_trips": len(safety["safety_trips"]),
        "path_completed": (failure is None and not runner.monitor.stopped_by_safety
                           and runner.time_s >= min(path.duration, runner.end_s) - 1e-6),
        "logs_aligned": aligned, "rss_end_of_run_mb": rss_end_of_run,
        "rss_after_analysis_mb": RssMb(),
        "lcm_log_bytes": recorder.path.stat().st_size,
        "signal_spool_bytes": sum(f.stat().st_size for f in spool.iterdir() if f.is_file())
        if spool.is_dir() else 0,
        "windows": windows, "minutes": minutes_log, "lcm_accounting": accounting,
        "lcm_all_accounted": all(v["published"] == v["recorded"] == v["in_lcm_log"]
                                 for v in accounting.values()),
        "bridge_statistics": stats, "bridge_final_state": bridge["state"],
        "rearm_after_s": REARM_AFTER_S, "rearms": operator.rearms,
        "bridge_events": [list(e) for e in bridge["events"]],
        "controller": {"statuses": runner.statuses, "commands": runner.commands,
                       "foreign_commands": runner.foreign_commands,
                       "tick": _Summary(runner.tick)},
        "krc": {"cycles": krc["cycles"], "misses": krc["misses"], "late_answers": krc["late"],
                "overruns": krc["overruns"], "overrun_max_s": krc["overrun_max_s"],
                "quality": krc["quality"], "round_trip": _Summary(krc["round_trip"])},
        "placement": chain.placement,
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                    "load_average_end": os.getloadavg()},
        "command": REGENERATE,
    }


def _Failure(r: dict) -> str:
    """Why the run ended early: the chain's failure, or the supervisor's safety stop."""
    if r["failure"]:
        return r["failure"]
    if r.get("stopped_by_safety"):
        return (f"the safety stop after the supervisor's trip ({r['safety_stop']} at "
                f"{r['safety_trip_time_s']:.3f} s; {r['safety_trips']} trips in all)")
    return "none"


def _Trips(r: dict) -> str:
    """The supervisor's trips (recorded, not acted on)."""
    if not r.get("safety_trips"):
        return "the supervisor recorded no trip"
    return (f"the supervisor recorded {r['safety_trips']} trips (the first: {r['safety_stop']} "
            f"at {r['safety_trip_time_s']:.3f} s)")


def _Spread(values) -> float:
    """(max - min) / median of the finite values (NaN if none)."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], float)
    if not v.size or np.median(v) == 0:
        return math.nan
    return float((v.max() - v.min()) / np.median(v))


def _ms(x) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{1e3 * x:.2f}"


def _num(x, fmt="{:.2f}") -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else fmt.format(x)


def Render(r: dict) -> str:
    """The report (Markdown) from the figures."""
    w = r["windows"]
    k = r["krc"]
    lines = [
        "# Soak run: the Paper path back and forth against a free-running KRC",
        "",
        "Generated by `benchmarks/soak.py` (every number in `soak.json`; regenerate with "
        f"`{r.get('command', REGENERATE)}`). The free-running chain: the controller, the FRI "
        "bridge and the simulated KRC in three processes; the KRC cycles on the wall clock "
        "and counts an answer later than one cycle, or none, as a miss; the bridge answers "
        "each measurement by its deadline from the freshest command (stale: the controller's "
        "answer to the previous status had not come). `Paper` (camera off, sensor noise on), "
        f"its path repeated back and forth (`grinding-sim --repeat {r['passes']}`), "
        f"{r['control_rate_hz']:.0f} Hz control, {1e3 * r['fri_cycle_s']:g} ms FRI cycle. "
        "The controller's supervisor records its trips but does not act on them "
        "(`safety.enabled: false`): this soaks the chain, so that a trip does not end it; the "
        "bridge's holds still latch, and an operator re-arms each. Signal logs spooled to "
        "disk, GC frozen around each process's loop. Timing on a "
        f"machine of {r['machine']['cpus']} cores (load average per window below): on a "
        "shared one the figures are upper bounds.",
        "",
        f"- simulated {r['sim_time_s'] / 60:.1f} min ({r['passes']} passes, path "
        f"{r['path_duration_s']:.0f} s) in {r['chain_wall_time_s'] / 60:.1f} min of wall time; "
        f"the KRC started {k['overruns']} of its {k['cycles']} cycles late itself (the latest "
        f"by {1e3 * k['overrun_max_s']:.1f} ms)",
        f"- KRC misses {k['misses']} ({100 * k['misses'] / max(1, k['cycles']):.3f} %), late "
        f"answers {k['late_answers']}; bridge stale answers "
        f"{r['bridge_statistics']['stale']} "
        f"({100 * r['bridge_statistics']['stale'] / max(1, r['bridge_statistics']['replies']):.3f}"
        " %)",
        f"- path completed: {'yes' if r['path_completed'] else 'no'}; failure: "
        f"{_Failure(r)}; {_Trips(r)}; bridge final state {r['bridge_final_state']}, holds "
        f"{r['bridge_statistics']['holds']}, re-armed {r.get('rearms', 0)} times by the "
        f"operator ({r.get('rearm_after_s', REARM_AFTER_S):g} s after each hold)",
        f"- every LCM message accounted for (published = recorded = in lcm.log): "
        f"{'yes' if r['lcm_all_accounted'] else 'NO'}",
        f"- resident memory of the controller's process: "
        f"{_num(w[0]['rss_mb']['controller'], '{:.0f}') if w else '-'} MB after the first "
        f"window, {_num(r['rss_end_of_run_mb'], '{:.0f}')} MB at the run's end "
        f"({_num(r['rss_after_analysis_mb'], '{:.0f}')} MB after this report's analysis: it "
        "reads the spooled logs through a memory map, whose pages count as resident until "
        "the kernel reclaims them)",
        "",
        f"## Per {r['window_minutes']:g}-minute window",
        "",
        "| window | end [min] | RSS controller / bridge / KRC [MB] | tracked Python objects | "
        "open files | tick p50 / p99 / max [ms] | bridge reply p99 [ms] | KRC round trip p99 "
        "[ms] | KRC misses / overruns | stale answers | GC pauses (gen 0/1/2), longest [ms] | "
        "force error rms / max [N] | path error rms [mm] | load average |",
        "|---" * 14 + "|",
    ]
    for x in w:
        gcs = x["gc"]
        counts = "/".join(str(gcs[f"gen{g}"]["count"]) for g in range(3))
        longest = max(gcs[f"gen{g}"]["max_s"] for g in range(3))
        rss = " / ".join(_num(x["rss_mb"][p], "{:.0f}") for p in ("controller", "bridge", "krc"))
        lines.append(
            f"| {x['window']} | {x['end_s'] / 60:.1f} | {rss} | {x['python_objects']} | "
            f"{x['open_files']} | {_ms(x['tick']['p50_s'])} / {_ms(x['tick']['p99_s'])} / "
            f"{_ms(x['tick']['max_s'])} | {_ms(x['bridge_reply']['p99_s'])} | "
            f"{_ms(x['krc_round_trip']['p99_s'])} | {x['krc_misses']} / {x['krc_overruns']} | "
            f"{x['bridge_stale']} | {counts}, {_ms(longest)} | "
            f"{_num(x.get('force_error_rms_N'))} / {_num(x.get('force_error_max_N'))} | "
            f"{_num(x.get('path_error_rms_mm'))} | {_num(x.get('load_average'), '{:.1f}')} |")
    spreads = {
        "resident memory": _Spread([x["rss_mb"]["controller"] for x in w]),
        "tick p50": _Spread([x["tick"]["p50_s"] for x in w]),
        "tick p99": _Spread([x["tick"]["p99_s"] for x in w]),
        "tick max": _Spread([x["tick"]["max_s"] for x in w]),
        "force error rms": _Spread([x.get("force_error_rms_N") for x in w]),
        "force error max": _Spread([x.get("force_error_max_N") for x in w]),
    }
    objects = [x["python_objects"] for x in w]
    lines += ["", "Spread over the windows, (max - min) / median (flat: within 10 %):", "",
              "| quantity | spread | flat |", "|---|---|---|"]
    for name, value in spreads.items():
        flat = "-" if not math.isfinite(value) else ("yes" if value <= 0.10 else "no")
        lines.append(f"| {name} | {100 * value:.1f} % | {flat} |")
    if objects:
        lines += ["", f"Tracked Python objects (the garbage collector's, frozen ones included): "
                  f"{objects[0]} after the first window, {objects[-1]} after the last "
                  f"({objects[-1] - objects[0]:+d})."]
    mins = r["minutes"]
    sizes = np.array([m["log_bytes"] for m in mins], float) / 1e6
    lines += ["", "## LCM log size per simulated minute", ""]
    if sizes.size:
        lines.append(f"{sizes.size} minutes: {sizes.mean():.2f} MB a minute on average "
                     f"(min {sizes.min():.2f}, max {sizes.max():.2f}); lcm.log "
                     f"{r['lcm_log_bytes'] / 1e6:.0f} MB in all; the spooled signal logs "
                     f"{r['signal_spool_bytes'] / 1e6:.0f} MB.")
        lines += ["", "| minute | " + " | ".join(str(m["minute"]) for m in mins) + " |",
                  "|---" * (len(mins) + 1) + "|",
                  "| MB | " + " | ".join(f"{s:.2f}" for s in sizes) + " |"]
    lines += ["", "## Every LCM message accounted for", "",
              "| channel | published | recorded | in lcm.log |", "|---|---|---|---|"]
    for channel, c in r["lcm_accounting"].items():
        lines.append(f"| {channel} | {c['published']} | {c['recorded']} | {c['in_lcm_log']} |")
    b = r["bridge_statistics"]
    lat = b["reply_latency"]
    lines += [
        "", "## The bridge's statistics at the end", "",
        f"- packets {b['packets']}, replies {b['replies']}, lost {b['lost']}, old "
        f"{b['ignored_old']}, malformed {b['malformed']}, counter restarts {b['resyncs']}, "
        f"refused {b['refused']}, clipped {b['clipped']}, stale {b['stale']}, waited "
        f"{b['waited']}, out-of-order commands {b['out_of_order_commands']}, commands naming "
        f"no status {b['unanswered_commands']}",
        f"- holds {b['holds']}, times armed {b['arms']}, strangers dropped {b['strangers']}",
        "- FRI quality: " + ", ".join(f"{q} {n}" for q, n in b["quality"].items()),
        f"- reply latency p50 / p99 / max {_ms(lat['p50_s'])} / {_ms(lat['p99_s'])} / "
        f"{_ms(lat['max_s'])} ms",
        f"- the KRC: {k['cycles']} cycles, {k['misses']} misses, {k['late_answers']} late "
        f"answers, {k['overruns']} overruns; round trip p50 / p99 / max "
        f"{_ms(k['round_trip']['p50_s'])} / {_ms(k['round_trip']['p99_s'])} / "
        f"{_ms(k['round_trip']['max_s'])} ms; quality " + ", ".join(
            f"{q} {n}" for q, n in k["quality"].items()),
        f"- the controller: {r['controller']['statuses']} statuses, "
        f"{r['controller']['commands']} commands, "
        f"{r['controller']['foreign_commands']} foreign commands heard; tick p50 / p99 / max "
        f"{_ms(r['controller']['tick']['p50_s'])} / {_ms(r['controller']['tick']['p99_s'])} / "
        f"{_ms(r['controller']['tick']['max_s'])} ms",
        f"- {DescribePlacement(r['placement'])}",
        f"- events: {'; '.join(f'{u / 1e6:.3f} s {e}' for u, e in r['bridge_events']) or 'none'}",
        "",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    """Runs the soak (or renders a previous one) and writes its report."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=30.0, help="simulated minutes (at least)")
    p.add_argument("--window-minutes", type=float, default=5.0, help="minutes per window")
    p.add_argument("--out", type=Path, default=None,
                   help="folder for lcm.log and the spooled signals (default: runs/soak)")
    p.add_argument("--json", type=Path, default=None, help="default benchmarks/soak.json")
    p.add_argument("--md", type=Path, default=None, help="default beside the json")
    p.add_argument("--smoke", action="store_true",
                   help="a few seconds, written into a temporary folder (the CI's check that "
                   "the script runs)")
    p.add_argument("--render", type=Path, default=None,
                   help="only render the report from this soak.json")
    args = p.parse_args(argv)
    if args.smoke:
        args.minutes, args.window_minutes = 0.05, 0.025
        folder = Path(tempfile.mkdtemp(prefix="soak-smoke-"))
        args.out = args.out or folder / "run"
        args.json = args.json or folder / "soak.json"
    json_path = args.json or HERE / "soak.json"
    md_path = args.md or json_path.with_suffix(".md")
    if args.render is not None:
        results = json.loads(args.render.read_text())
    else:
        results = StrictJson(Run(args.minutes, args.window_minutes,
                                 args.out or Path("runs/soak")))
        WriteText(json_path, json.dumps(results, indent=1) + "\n")
    WriteText(md_path, Render(results))
    print(f"wrote {md_path}" + ("" if args.render else f" and {json_path}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
