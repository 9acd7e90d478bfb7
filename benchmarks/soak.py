"""Soak run: the Paper path ground back and forth for half an hour through the hardware chain.

    python3 benchmarks/soak.py [--minutes 30] [--window-minutes 5] [--out DIR]
    python3 benchmarks/soak.py --render benchmarks/soak.json   # the report again

The lockstep loopback (``grinding.diagrams.hardware_loopback``: controller ->
LCM memq -> bridge -> FRI UDP 127.0.0.1 -> simulated KRC) runs the ``Paper``
scenario (camera off, sensor noise on) with its path repeated back and forth
(``grinding.config.RepeatPath``, as ``grinding-sim --repeat N``) until it
lasts ``--minutes`` of simulated time. Every LCM message is recorded to
``DIR/lcm.log``; the controller's and the KRC's signal logs are spooled to
``DIR/.signals`` as the run goes (``grinding.hardware.signal_spool``); the
garbage collector is frozen around the run (``FrozenGc``).

Measured, per window of ``--window-minutes`` simulated minutes: the
process's resident memory and tracked Python objects and open file
descriptors at the window's end, the controller tick's, the bridge reply's
and the KRC round trip's p50 / p99 / max, the garbage collector's pauses,
and, from the spooled logs after the run, the force error (filtered normal
force - F_d while grinding) and the in-plane path error. Per simulated
minute: the LCM log's size. At the end: the messages published on each
channel (the bridge's statuses and wrenches, the controller's commands)
against those the recorder handled and those in lcm.log, and the bridge's
statistics. Flat means within 10 % ((max - min) / median over the windows).

Writes ``benchmarks/soak.json`` (every number) and ``benchmarks/soak.md``
(the report) unless told otherwise. Asserts nothing.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from grinding.config import LoadScenario, RepeatPath
from grinding.config.outputs import WriteText
from grinding.control.trajectory import MakePath
from grinding.diagrams.hardware_loopback import HardwareLoopback
from grinding.evaluation.metrics import ComputeMetrics, StrictJson
from grinding.evaluation.run import MakeLog
from grinding.hardware.lcm_log import ReadLcmLog, StartRunRecording
from grinding.hardware.timing import FrozenGc, GcPauses, LatencyHistogram

HERE = Path(__file__).resolve().parent


def RssMb() -> float:
    """The process's resident memory [MB] (Linux /proc)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return math.nan


def OpenFiles() -> int:
    """Open file descriptors of the process (Linux /proc)."""
    try:
        return len(os.listdir("/proc/self/fd"))
    except OSError:
        return -1


def _Summary(h: LatencyHistogram) -> dict:
    s = h.Summary()
    return {"count": s["count"], "p50_s": s["p50_s"], "p99_s": s["p99_s"], "max_s": s["max_s"]}


def Run(minutes: float, window_minutes: float, out: Path) -> dict:
    """Runs the soak; returns every figure."""
    base = LoadScenario(name="Paper", overrides=["camera.enabled=false"])
    first = MakePath(base).duration
    one_pass = MakePath(RepeatPath(base, 2)).duration - first  # each way as long
    passes = max(1, 1 + math.ceil((60.0 * minutes - first) / one_pass))
    scenario = RepeatPath(base, passes)
    out.mkdir(parents=True, exist_ok=True)
    chain = HardwareLoopback(scenario, None, spool_dir=out / ".signals")
    recorder = StartRunRecording(chain.lcm, out, chain.scenario)
    cycle = chain.scenario.hardware.fri_cycle_s
    cycles_per_minute = round(60.0 / cycle)
    cycles_per_window = round(60.0 * window_minutes / cycle)
    gc_pauses = GcPauses()
    windows: list[dict] = []
    minutes_log: list[dict] = []
    state = {"tick": chain.runner.tick.Copy(), "reply": chain.core.stats.latency.Copy(),
             "trip": chain.krc.round_trip.Copy(), "wall": time.perf_counter(),
             "log_bytes": 0}

    def on_cycle(k: int) -> None:
        done = k + 1
        if done % cycles_per_minute == 0:
            size = recorder.path.stat().st_size
            minutes_log.append({"minute": done // cycles_per_minute,
                                "log_bytes": size - state["log_bytes"],
                                "messages": recorder.count})
            state["log_bytes"] = size
        if done % cycles_per_window:
            return
        now = time.perf_counter()
        runner, core, krc = chain.runner, chain.core, chain.krc
        windows.append({
            "window": len(windows) + 1, "end_s": done * cycle,
            "wall_s": now - state["wall"], "rss_mb": RssMb(),
            "python_objects": len(gc.get_objects()) + gc.get_freeze_count(),
            "open_files": OpenFiles(),
            "tick": _Summary(runner.tick.Since(state["tick"])),
            "bridge_reply": _Summary(core.stats.latency.Since(state["reply"])),
            "krc_round_trip": _Summary(krc.round_trip.Since(state["trip"])),
            "gc": gc_pauses.Take(), "bridge_state": core.state.name,
            "load_average": os.getloadavg()[0],
            "bridge_holds": core.stats.holds,
        })
        state.update(tick=runner.tick.Copy(), reply=core.stats.latency.Copy(),
                     trip=krc.round_trip.Copy(), wall=now)
        print(f"window {len(windows)}: {done * cycle / 60:.1f} min simulated, "
              f"{windows[-1]['wall_s']:.0f} s wall, RSS {windows[-1]['rss_mb']:.0f} MB, tick "
              f"p99 {windows[-1]['tick']['p99_s'] * 1e3:.2f} ms", file=sys.stderr, flush=True)

    wall_start = time.perf_counter()
    with FrozenGc():
        gc_pauses.Take()  # the freeze's own collection
        failure, wall = chain.Run(progress=False, on_cycle=on_cycle)
    gc_pauses.Close()
    recorder.Close()
    rss_end_of_run = RssMb()
    # The force and path errors per window, from the spooled logs (a window at a time).
    truth, t_krc = chain.krc.Log(mmap=True)
    signals, t_ctrl = chain.runner.Log(mmap=True)
    path = chain.runner.loop.path
    grinding_start = path.segment_start_times[1]
    n = min(t_krc.size, t_ctrl.size)
    aligned = bool(n) and np.allclose(t_krc[:n:997], t_ctrl[:n:997], atol=1e-9)
    for w in windows:
        i0 = int(np.searchsorted(t_krc[:n], w["end_s"] - 60.0 * window_minutes - 1e-9))
        i1 = int(np.searchsorted(t_krc[:n], w["end_s"] - 1e-9))
        raw = {k: np.array(v[i0:i1]) for k, v in signals.items()}
        raw.update({k: np.array(v[i0:i1]) for k, v in truth.items()})
        log = MakeLog(raw, np.array(t_krc[i0:i1]), chain.scenario)
        m = ComputeMetrics(log, chain.scenario.task.ramp_time_s, grinding_start, path.duration,
                           chain.scenario.transition.D_initial_m)
        w.update({key: m[key] for key in ("grinding_samples", "force_error_rms_N",
                                          "force_error_max_N", "path_error_rms_mm",
                                          "path_error_max_mm", "contact_force_min_grinding_N")})
        del raw, log
    # Every message accounted for: published, handled by the recorder, in the file.
    h = chain.scenario.hardware
    published = {**chain.core.stats.published, h.command_channel: chain.runner.commands}
    in_file: dict[str, int] = {}
    for _, channel, _ in ReadLcmLog(recorder.path):
        in_file[channel] = in_file.get(channel, 0) + 1
    channels = sorted(set(published) | set(recorder.counts) | set(in_file))
    accounting = {c: {"published": published.get(c, 0), "recorded": recorder.counts.get(c, 0),
                      "in_lcm_log": in_file.get(c, 0)} for c in channels}
    core = chain.core
    return {
        "scenario": "Paper", "passes": passes, "path_duration_s": path.duration,
        "sim_time_s": chain.krc.time_s, "wall_time_s": time.perf_counter() - wall_start,
        "chain_wall_time_s": wall, "realtime_factor": chain.krc.time_s / wall,
        "fri_cycle_s": cycle, "control_rate_hz": chain.scenario.control.rate_hz,
        "window_minutes": window_minutes, "failure": failure,
        "path_completed": failure is None and chain.runner.time_s >= path.duration,
        "logs_aligned": aligned, "rss_end_of_run_mb": rss_end_of_run,
        "rss_after_analysis_mb": RssMb(),
        "lcm_log_bytes": recorder.path.stat().st_size,
        "signal_spool_bytes": sum(f.stat().st_size for f in (out / ".signals").iterdir()),
        "windows": windows, "minutes": minutes_log, "lcm_accounting": accounting,
        "lcm_all_accounted": all(v["published"] == v["recorded"] == v["in_lcm_log"]
                                 for v in accounting.values()),
        "bridge_statistics": core.stats.Summary(), "bridge_final_state": core.state.name,
        "bridge_events": [list(e) for e in core.events],
        "controller": {"statuses": chain.runner.statuses, "commands": chain.runner.commands,
                       "foreign_commands": chain.runner.foreign_commands,
                       "tick": _Summary(chain.runner.tick)},
        "krc": {"cycles": chain.krc.cycles, "misses": chain.krc.misses,
                "late_answers": chain.krc.late, "round_trip": _Summary(chain.krc.round_trip)},
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                    "load_average_end": os.getloadavg()},
    }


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
    loads = any("load_average" in x for x in w)
    lines = [
        "# Soak run: the Paper path back and forth through the hardware chain",
        "",
        "Generated by `benchmarks/soak.py` (every number in `soak.json`). The lockstep loopback "
        "(controller -> LCM memq -> FRI bridge -> UDP 127.0.0.1 -> simulated KRC) on `Paper` "
        "(camera off, sensor noise on), its path repeated back and forth "
        f"(`grinding-sim --repeat {r['passes']}`), {r['control_rate_hz']:.0f} Hz control, "
        f"{1e3 * r['fri_cycle_s']:g} ms FRI cycle. Signal logs spooled to disk, GC frozen "
        "around the run. Timing on a shared 2-core machine (other jobs running): the "
        "latencies are upper bounds, to be measured again on a quiet machine.",
        "",
        f"- simulated {r['sim_time_s'] / 60:.1f} min ({r['passes']} passes, path "
        f"{r['path_duration_s']:.0f} s) in {r['chain_wall_time_s'] / 60:.1f} min of wall time "
        f"({r['realtime_factor']:.2f}x real time)",
        f"- path completed: {'yes' if r['path_completed'] else 'no'}; failure: "
        f"{r['failure'] or 'none'}; bridge final state {r['bridge_final_state']}, holds "
        f"{r['bridge_statistics']['holds']}",
        f"- every LCM message accounted for (published = recorded = in lcm.log): "
        f"{'yes' if r['lcm_all_accounted'] else 'NO'}",
        f"- resident memory: {_num(w[0]['rss_mb'], '{:.0f}') if w else '-'} MB after the "
        f"first window, {_num(r['rss_end_of_run_mb'], '{:.0f}')} MB at the run's end "
        f"({_num(r['rss_after_analysis_mb'], '{:.0f}')} MB after this report's analysis: it "
        "reads the spooled logs through a memory map, whose pages count as resident until "
        "the kernel reclaims them)",
        "",
        f"## Per {r['window_minutes']:g}-minute window",
        "",
        "| window | end [min] | RSS [MB] | tracked Python objects | open files | tick p50 / p99 "
        "/ max [ms] | bridge reply p99 [ms] | KRC round trip p99 [ms] | GC pauses (gen 0/1/2), "
        "longest [ms] | force error rms / max [N] | path error rms [mm] | real time |"
        + (" load average |" if loads else ""),
        "|---" * (13 if loads else 12) + "|",
    ]
    for x in w:
        gcs = x["gc"]
        counts = "/".join(str(gcs[f"gen{g}"]["count"]) for g in range(3))
        longest = max(gcs[f"gen{g}"]["max_s"] for g in range(3))
        rt = 60.0 * r["window_minutes"] / x["wall_s"] if x["wall_s"] > 0 else math.nan
        lines.append(
            f"| {x['window']} | {x['end_s'] / 60:.0f} | {x['rss_mb']:.0f} | "
            f"{x['python_objects']} | {x['open_files']} | {_ms(x['tick']['p50_s'])} / "
            f"{_ms(x['tick']['p99_s'])} / {_ms(x['tick']['max_s'])} | "
            f"{_ms(x['bridge_reply']['p99_s'])} | {_ms(x['krc_round_trip']['p99_s'])} | "
            f"{counts}, {_ms(longest)} | {_num(x.get('force_error_rms_N'))} / "
            f"{_num(x.get('force_error_max_N'))} | {_num(x.get('path_error_rms_mm'))} | "
            f"{rt:.2f}x |" + (f" {_num(x.get('load_average'), '{:.1f}')} |" if loads else ""))
    spreads = {
        "resident memory": _Spread([x["rss_mb"] for x in w]),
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
    k = r["krc"]
    lines += [
        "", "## The bridge's statistics at the end", "",
        f"- packets {b['packets']}, replies {b['replies']}, lost {b['lost']}, old "
        f"{b['ignored_old']}, malformed {b['malformed']}, counter restarts {b['resyncs']}, "
        f"clipped {b['clipped']}, out-of-order commands {b['out_of_order_commands']}",
        f"- holds {b['holds']}, times armed {b['arms']}, strangers dropped {b['strangers']}",
        "- FRI quality: " + ", ".join(f"{q} {n}" for q, n in b["quality"].items()),
        f"- reply latency p50 / p99 / max {_ms(lat['p50_s'])} / {_ms(lat['p99_s'])} / "
        f"{_ms(lat['max_s'])} ms",
        f"- the KRC: {k['cycles']} cycles, {k['misses']} misses, {k['late_answers']} answers "
        f"later than one cycle; round trip p50 / p99 / max {_ms(k['round_trip']['p50_s'])} / "
        f"{_ms(k['round_trip']['p99_s'])} / {_ms(k['round_trip']['max_s'])} ms",
        f"- the controller: {r['controller']['statuses']} statuses, "
        f"{r['controller']['commands']} commands, "
        f"{r['controller']['foreign_commands']} foreign commands heard; tick p50 / p99 / max "
        f"{_ms(r['controller']['tick']['p50_s'])} / {_ms(r['controller']['tick']['p99_s'])} / "
        f"{_ms(r['controller']['tick']['max_s'])} ms",
        f"- events: {'; '.join(f'{u / 1e6:.3f} s {e}' for u, e in r['bridge_events'])}",
        "",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    """Runs the soak (or renders a previous one) and writes its report."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=30.0, help="simulated minutes (at least)")
    p.add_argument("--window-minutes", type=float, default=5.0, help="minutes per window")
    p.add_argument("--out", type=Path, default=Path("runs/soak"),
                   help="folder for lcm.log and the spooled signals (default: runs/soak)")
    p.add_argument("--json", type=Path, default=HERE / "soak.json")
    p.add_argument("--md", type=Path, default=HERE / "soak.md")
    p.add_argument("--render", type=Path, default=None,
                   help="only render the report from this soak.json")
    args = p.parse_args(argv)
    if args.render is not None:
        results = json.loads(args.render.read_text())
    else:
        results = StrictJson(Run(args.minutes, args.window_minutes, args.out))
        WriteText(args.json, json.dumps(results, indent=1) + "\n")
    WriteText(args.md, Render(results))
    print(f"wrote {args.md}" + ("" if args.render else f" and {args.json}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
