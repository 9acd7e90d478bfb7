"""Benchmark: the hardware chain against a free-running KRC: its deadlines, loss and jitter.

    .venv/bin/python benchmarks/hardware_latency.py    # regenerates hardware_latency.md, .json
    .venv/bin/python benchmarks/hardware_latency.py --target-minutes 2   # shorter targets
    .venv/bin/python benchmarks/hardware_latency.py --smoke    # seconds (CI): into a temp dir
    .venv/bin/python benchmarks/hardware_latency.py --render benchmarks/hardware_latency.json

The regeneration (the first command: two 10-minute target runs, the direct
simulation they are compared with, twelve impairment cases) takes about 45
minutes on a quiet 2-core machine; timing on a shared one says more about
the other jobs than about the chain (the report gives the load average).

Every run is the free-running chain (``grinding.diagrams.free_running``):
the controller in this process, the FRI bridge and the simulated KRC in
processes of their own; the KRC cycles on the wall clock and counts an
answer later than one cycle, or none, as a miss (its FRI quality from the
miss statistics); the bridge answers each measurement by its deadline
(``hardware.command_wait_fraction`` of the cycle) from the freshest command,
a stale answer when the controller's answer to the previous status has not
come. Camera off, sensor noise on.

1. The targets (issue 26): ``Paper`` back and forth
   (``grinding.config.RepeatPath``) for ``--target-minutes`` of simulated time
   at 500 Hz control with a 2 ms FRI cycle (the paper's) and at 1 kHz with
   1 ms, the link clean. At 500 Hz: no KRC miss, at most 0.1 % stale
   answers, the bridge's reply p99 at most 0.5 ms, and the grinding within
   the loopback's bounds of the direct simulation of the same scenario
   (``CompareMetrics``: within 10 %, the force errors within 1 N). At 1 kHz:
   at most 0.1 % misses; the rest reported.
2. ``Short`` (camera off, noise on), its whole path, at both rates, with the
   link between the KRC and the bridge impaired on 127.0.0.1
   (``grinding.hardware.simulated_krc.LinkImpairment``, the free-running KRC's
   ``link``): clean; 1 % and 5 % of the packets lost at random; bursts of 10
   lost every 2 s; every packet delayed by a uniform 0-1 ms (on the KRC's
   sender thread); and, clean again, with the garbage collector not frozen.
   An operator re-arms the bridge ``--rearm-after`` seconds after each hold
   (SIGUSR1, as on the real bridge); it arms again once the link is healthy:
   a hold recovered. The controller is not told of the hold: the path
   completes only if its own supervisor did not stop it meanwhile.
3. The bridge alone, with a controller that answers at once (no diagram):
   its reply latency in process (the core) and over UDP 127.0.0.1.

Per run: the KRC's misses and late answers, its overruns (cycles it started
late itself: its simulation did not keep real time), the bridge's stale
answers, holds latched and recovered, the time not armed, the controller
tick, the bridge's reply latency (packet in, reply out) and the KRC's round
trip (send, kernel receive time of the answer), p50 / p99 / max; the force
error while grinding (filtered normal force - F_d, rms / max) and the path
error; whether the path completed. Writes ``benchmarks/hardware_latency.json``
(every number) and ``hardware_latency.md`` (the tables); asserts nothing.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import socket
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from drake import lcmt_iiwa_status

from grinding.config import LoadScenario, RepeatPath
from grinding.config.outputs import WriteText
from grinding.control.trajectory import MakePath
from grinding.diagrams.free_running import DescribePlacement, RearmingOperator
from grinding.evaluation.hardware_runs import CompareMetrics, RunFreeRunningLoopback
from grinding.evaluation.metrics import StrictJson
from grinding.evaluation.run import RunScenario
from grinding.hardware import fri_packets as fri
from grinding.hardware.fri_bridge import BridgeConfig, FriBridgeCore, FriBridgeUdp
from grinding.hardware.latency import GcPauses, LatencyHistogram
from grinding.hardware.lcm_messages import MakeCommand
from grinding.model.kinematics import StartPose

HERE = Path(__file__).resolve().parent
RATES = ((500.0, 0.002), (1000.0, 0.001))
REGENERATE = ".venv/bin/python benchmarks/hardware_latency.py"
# The targets.
TARGET_MISSES_500 = 0
TARGET_STALE_FRACTION = 0.001
TARGET_REPLY_P99_S = 0.5e-3
TARGET_MISS_FRACTION_1K = 0.001


def RateOverrides(rate_hz: float, cycle_s: float) -> list[str]:
    """The overrides of a control rate and its FRI cycle (camera off)."""
    return ["camera.enabled=false", f"control.rate_hz={rate_hz}",
            f"hardware.fri_cycle_s={cycle_s}", f"plant.time_step={min(cycle_s, 0.002)}"]


def Cases(cycle_s: float) -> list[tuple[str, dict, bool]]:
    """(name, LinkImpairment arguments, GC frozen) of each impairment case."""
    return [
        ("clean", {}, True),
        ("1 % loss", {"loss": 0.01, "seed": 1}, True),
        ("5 % loss", {"loss": 0.05, "seed": 2}, True),
        ("bursts of 10", {"burst_length": 10, "burst_every": round(2.0 / cycle_s)}, True),
        ("1 ms jitter", {"jitter_s": 0.001, "seed": 3}, True),
        ("clean, GC not frozen", {}, False),
    ]


def NotArmedSeconds(events: list, end_s: float) -> float:
    """The bridge's time not armed after it first armed [s of the KRC's time], from its
    events ((status utime, what happened): "armed", "hold: ...", "re-armed: ...")."""
    total, since, armed_once = 0.0, None, False
    for utime, text in events:
        t = utime / 1e6
        if text == "armed":
            armed_once = True
            if since is not None:
                total += t - since
                since = None
        elif armed_once and since is None:
            since = t
    if since is not None:
        total += max(0.0, end_s - since)
    return total


def _Triple(summary: dict, key: str) -> list[float]:
    return [summary[f"{key}_{q}_s"] for q in ("p50", "p99", "max")]


def Run(scenario, name: str, link: dict, freeze_gc: bool, rearm_after_s: float,
        duration_s: float | None, rate_hz: float, cycle_s: float) -> dict:
    """One free-running run's figures (and its metrics, for the comparison)."""
    pauses = GcPauses()
    operator = RearmingOperator(rearm_after_s, pauses.Take)
    load_start = os.getloadavg()[0]
    try:
        m, _ = RunFreeRunningLoopback(scenario, None, figures=False, progress=False,
                                      duration_s=duration_s, link=link or None,
                                      on_tick=operator, freeze_gc=freeze_gc)
        gc_pauses = pauses.Take()
    finally:
        pauses.Close()
    events = m["bridge_events"]
    holds = [e for _, e in events if e.startswith("hold")]
    stats = m["bridge_statistics"]
    return {
        "case": name, "rate_hz": rate_hz, "fri_cycle_s": cycle_s, "link": link,
        "gc_frozen": freeze_gc, "cycles": m["krc_cycles"], "krc_misses": m["krc_misses"],
        "krc_miss_fraction": m["krc_miss_fraction"], "krc_late_answers": m["krc_late_answers"],
        "krc_overruns": m["krc_overruns"], "krc_overrun_max_s": m["krc_overrun_max_s"],
        "krc_quality": m["krc_quality"], "bridge_lost": m["bridge_lost_packets"],
        "stale": m["bridge_stale_answers"], "stale_fraction": m["bridge_stale_fraction"],
        "unanswered_commands": m["bridge_unanswered_commands"],
        "holds": m["bridge_holds"], "recovered": max(0, m["bridge_arms"] - 1),
        "rearms": operator.rearms,
        "not_armed_s": NotArmedSeconds(events, m.get("sim_time_s", 0.0)),
        "hold_reasons": sorted({h.split(": ", 1)[1].split(" (")[0] for h in holds}),
        "final_state": m["bridge_final_state"],
        "controller_tick_s": _Triple(m, "controller_tick"),
        "bridge_reply_s": _Triple(m, "bridge_reply_latency"),
        "krc_round_trip_s": _Triple(m, "krc_round_trip"),
        "force_error_rms_N": m.get("force_error_rms_N", math.nan),
        "force_error_max_N": m.get("force_error_max_N", math.nan),
        "path_error_rms_mm": m.get("path_error_rms_mm", math.nan),
        "gc_pauses": gc_pauses, "placement": m["placement"],
        "completed": m["completed"], "failure": m["failure"],
        "safety_stop": m.get("safety_stop"),
        "safety_trips": [t["reason"] for t in m.get("safety_trips", [])],
        "sim_time_s": m.get("sim_time_s", math.nan), "wall_time_s": m.get("wall_time_s"),
        "load_average": [load_start, os.getloadavg()[0]],
        "dropped": m["krc_link_dropped"], "injected_delay": m["krc_link_delay"],
        "bridge_waited": stats["waited"], "metrics": m,
    }


def Targets(minutes: float, rearm_after_s: float) -> list[dict]:
    """The target runs: Paper back and forth for ``minutes`` at each rate, clean; the
    500 Hz one compared with the direct simulation of the same scenario."""
    out = []
    for rate, cycle in RATES:
        base = LoadScenario(name="Paper", overrides=RateOverrides(rate, cycle))
        first = MakePath(base).duration
        one_pass = MakePath(RepeatPath(base, 2)).duration - first
        passes = max(1, 1 + math.ceil((60.0 * minutes - first) / one_pass))
        scenario = RepeatPath(base, passes) if passes > 1 else base
        duration = 60.0 * minutes
        run = Run(scenario, f"Paper, {minutes:g} min", {}, True, rearm_after_s, duration,
                  rate, cycle)
        run["passes"] = passes
        if rate == RATES[0][0]:
            direct, _ = RunScenario(scenario, out_dir=None, replay=False, figures=False,
                                    progress=False, duration_s=duration)
            run["compared"] = {k: list(v) for k, v in CompareMetrics(direct,
                                                                     run["metrics"]).items()}
            run["within_bounds"] = all(v[2] for v in run["compared"].values())
        out.append(run)
        print(f"target {rate:.0f} Hz: misses {run['krc_misses']}, stale {run['stale']}, reply "
              f"p99 {1e3 * run['bridge_reply_s'][1]:.3f} ms, completed {run['completed']}",
              flush=True)
    return out


def Impairments(duration_s: float | None, rearm_after_s: float, names=None) -> list[dict]:
    """The impairment cases on Short at each rate."""
    out = []
    for rate, cycle in RATES:
        for name, link, freeze in Cases(cycle):
            if names is not None and name not in names:
                continue
            s = LoadScenario(name="Short", overrides=RateOverrides(rate, cycle))
            case = Run(s, name, link, freeze, rearm_after_s, duration_s, rate, cycle)
            out.append(case)
            print(f"{rate:.0f} Hz, {name}: misses {case['krc_misses']}, stale {case['stale']}, "
                  f"holds {case['holds']}, recovered {case['recovered']}, completed "
                  f"{case['completed']}", flush=True)
    return out


def _Measurement(seq: int, q: np.ndarray) -> bytes:
    p = fri.NewMeasurement()
    p["head"]["send_seq"] = seq & 0xFFFF
    p["intf"]["state"] = fri.STATE_CMD
    p["intf"]["quality"] = fri.QUALITY_PERFECT
    p["robot"]["power"] = fri.ALL_DRIVES_ON
    p["robot"]["control"] = fri.CTRL_JNT_IMP
    p["data"]["q_msr"] = q
    p["data"]["q_cmd"] = q
    return fri.Encode(p)


def _Hist(h: LatencyHistogram) -> list[float]:
    s = h.Summary()
    return [s["p50_s"], s["p99_s"], s["max_s"]]


class _AnsweringBus:
    """An in-process bus whose controller answers each status at once."""

    def __init__(self, config):
        self.config = config
        self._handlers, self._queue = {}, []

    def Subscribe(self, channel, handler):
        self._handlers.setdefault(channel, []).append(handler)

    def Publish(self, channel, data):
        if channel == self.config.status_channel:
            msg = lcmt_iiwa_status.decode(data)
            self._queue.append(MakeCommand(msg.utime, np.array(msg.joint_position_measured),
                                           np.zeros(7)).encode())

    def HandleSubscriptions(self, timeout_millis):
        n = len(self._queue)
        while self._queue:
            data = self._queue.pop(0)
            for handler in self._handlers.get(self.config.command_channel, ()):
                handler(data)
        return n


def BridgeAlone(packets: int) -> dict:
    """The bridge's own reply latency, in process and over UDP (a bus that answers at once)."""
    s = LoadScenario(name="Short")
    config = dataclasses.replace(BridgeConfig.FromScenario(s), command_wait_s=0.0)
    q = StartPose(s)
    clock = {"t": 0.0}
    core = FriBridgeCore(config, _AnsweringBus(config), clock=lambda: clock["t"])
    times = LatencyHistogram()
    data = [_Measurement(k, q) for k in range(packets)]
    for k in range(packets):
        clock["t"] = k * config.cycle_s
        start = time.perf_counter()
        core.OnMeasurement(data[k])
        times.Add(time.perf_counter() - start)
    out = {"packets": packets, "core_reply_s": _Hist(times)}
    core = FriBridgeCore(config, _AnsweringBus(config), clock=lambda: clock["t"])
    udp = FriBridgeUdp(core, "127.0.0.1", 0, silence_timeout_s=1.0)
    stop = threading.Event()
    thread = threading.Thread(target=udp.Serve, args=(stop,), daemon=True)
    thread.start()
    krc = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    krc.bind(("127.0.0.1", 0))
    krc.connect(udp.address)
    krc.settimeout(1.0)
    trip = LatencyHistogram()
    for k in range(packets):
        clock["t"] = k * config.cycle_s
        start = time.perf_counter()
        krc.send(data[k])
        krc.recv(4096)
        trip.Add(time.perf_counter() - start)
    stop.set()
    thread.join(timeout=5)
    udp.Close()
    krc.close()
    out["udp_round_trip_s"] = _Hist(trip)
    out["udp_bridge_reply_s"] = _Hist(core.stats.latency)
    return out


def _ms(triple) -> str:
    return " / ".join("-" if x is None or not math.isfinite(x) else f"{1e3 * x:.2f}"
                      for x in triple)


def _Gc(pauses: dict) -> str:
    counts = "/".join(str(pauses[f"gen{g}"]["count"]) for g in range(3))
    longest = max(pauses[f"gen{g}"]["max_s"] for g in range(3))
    return f"{counts}, {1e3 * longest:.2f}"


def _num(x, fmt="{:.2f}") -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else fmt.format(x)


def _Completed(c: dict) -> str:
    text = "yes" if c["completed"] else "no"
    if not c["completed"] and c["failure"]:
        text += f" ({c['failure'].split(':')[0]})"
    elif not c["completed"] and c.get("safety_stop"):
        text += f" (supervisor: {', '.join(dict.fromkeys(c['safety_trips']))})"
    return text


def _Load(c: dict) -> str:
    return " -> ".join(f"{x:.1f}" for x in c["load_average"])


def _Verdict(ok: bool) -> str:
    return "met" if ok else "**missed**"


def RenderTargets(rows: list[dict]) -> list[str]:
    """The targets' table, each figure against its target."""
    lines = ["## The targets: Paper back and forth, clean link", "",
             "| rate | simulated | KRC misses | stale answers | bridge reply p50 / p99 / max "
             "[ms] | grinding (force error rms / max [N], path error rms [mm]) | path completed "
             "| KRC overruns | load average | verdict |", "|---" * 10 + "|"]
    for r in rows:
        stale = f"{r['stale']} ({100 * r['stale_fraction']:.3f} %)"
        misses = f"{r['krc_misses']} ({100 * r['krc_miss_fraction']:.3f} %)"
        grinding = (f"{_num(r['force_error_rms_N'])} / {_num(r['force_error_max_N'])}, "
                    f"{_num(r['path_error_rms_mm'])}")
        if r["rate_hz"] == RATES[0][0]:
            checks = {"misses": r["krc_misses"] <= TARGET_MISSES_500,
                      "stale": r["stale_fraction"] <= TARGET_STALE_FRACTION,
                      "reply p99": r["bridge_reply_s"][1] <= TARGET_REPLY_P99_S,
                      "grinding": bool(r.get("within_bounds")) and r["completed"]}
            grinding += "; " + ("within" if r.get("within_bounds") else "**outside**") + \
                " the direct simulation's bounds"
        else:
            checks = {"misses": r["krc_miss_fraction"] <= TARGET_MISS_FRACTION_1K}
        verdict = "; ".join(f"{k} {_Verdict(v)}" for k, v in checks.items())
        lines.append(
            f"| {r['rate_hz']:.0f} Hz / {1e3 * r['fri_cycle_s']:g} ms | {r['sim_time_s'] / 60:.1f}"
            f" min | {misses} | {stale} | {_ms(r['bridge_reply_s'])} | {grinding} | "
            f"{_Completed(r)} | {r['krc_overruns']} | {_Load(r)} | {verdict} |")
    lines += ["", f"Targets (issue 26): at 500 Hz, {TARGET_MISSES_500} misses, at most "
              f"{100 * TARGET_STALE_FRACTION:g} % stale answers, reply p99 at most "
              f"{1e3 * TARGET_REPLY_P99_S:g} ms, the grinding within the loopback's bounds "
              "(CompareMetrics: 10 %, force errors 1 N); at 1 kHz at most "
              f"{100 * TARGET_MISS_FRACTION_1K:g} % misses.", ""]
    for r in rows:
        bad = {k: v for k, v in r.get("compared", {}).items() if not v[2]}
        if bad:
            lines.append(f"{r['rate_hz']:.0f} Hz outside the bounds: " + "; ".join(
                f"{k} {_num(v[1], '{:.3g}')} (direct {_num(v[0], '{:.3g}')})"
                for k, v in bad.items()) + ".")
    return lines


def RenderCases(rows: list[dict]) -> list[str]:
    """The impairment cases' tables, one per rate."""
    lines = []
    for rate, _cycle in RATES:
        group = [c for c in rows if c["rate_hz"] == rate]
        if not group:
            continue
        lines += [
            f"## Short at {rate:.0f} Hz control, {1e3 * group[0]['fri_cycle_s']:g} ms FRI "
            "cycle, the link impaired", "",
            "| case | packets lost | KRC misses / late / overruns | stale answers | holds "
            "latched / recovered | controller tick p50 / p99 / max [ms] | bridge reply p50 / "
            "p99 / max [ms] | KRC round trip p50 / p99 / max [ms] | GC pauses gen 0/1/2, "
            "longest [ms] | force error rms / max [N] | path completed | load |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for c in group:
            lines.append(
                f"| {c['case']} | {c['dropped']} of {c['cycles']} | {c['krc_misses']} / "
                f"{c['krc_late_answers']} / "
                f"{c['krc_overruns']} | {c['stale']} | {c['holds']} / {c['recovered']} | "
                f"{_ms(c['controller_tick_s'])} | {_ms(c['bridge_reply_s'])} | "
                f"{_ms(c['krc_round_trip_s'])} | {_Gc(c['gc_pauses'])} | "
                f"{_num(c['force_error_rms_N'])} / {_num(c['force_error_max_N'])} | "
                f"{_Completed(c)} | {_Load(c)} |")
        reasons = sorted({reason for c in group for reason in c["hold_reasons"]})
        if reasons:
            lines += ["", "Holds latched for: " + "; ".join(reasons) + ". Force error \"-\": "
                      "the run never reached the grinding (t_impact + w + 0.5 s)."]
        lines.append("")
    return lines


def Render(r: dict) -> str:
    """The tables (Markdown)."""
    lines = [
        "# The hardware chain against a free-running KRC",
        "",
        "Generated by `benchmarks/hardware_latency.py` (every number in "
        f"`hardware_latency.json`; regenerate with `{REGENERATE}`). Three processes: the "
        "controller, the FRI bridge and the simulated KRC, which cycles on the wall clock and "
        "counts an answer later than one cycle, or none, as a miss (quality from the miss rate "
        "over the last 100 cycles: OK up to 10 %, BAD up to 20 %); the bridge answers each "
        "measurement by its deadline from the freshest command (stale: the controller's answer "
        "to the previous status had not come). Camera off, sensor noise on. Overruns: cycles "
        "the KRC itself started late (its simulation did not keep real time on this machine). "
        f"Machine: {r['machine']['cpus']} cores, load average {r['load_average'][0]:.1f} at "
        "the end (each row gives it at its start and end): on a shared machine the figures "
        "are upper bounds.",
        "",
    ]
    first = (r.get("targets") or r.get("loopback") or [{}])[0]
    if first.get("placement"):
        text = DescribePlacement(first["placement"])
        lines += [text[0].upper() + text[1:] + " (every run's is in the json).", ""]
    if r.get("targets"):
        lines += RenderTargets(r["targets"]) + [""]
    if r.get("loopback"):
        lines += [f"The operator re-arms the bridge {r['rearm_after_s']:g} s after each hold "
                  f"(SIGUSR1); runs over {r['duration']}.", ""]
        lines += RenderCases(r["loopback"])
    b = r.get("bridge_alone")
    if b:
        lines += [
            f"## The bridge alone ({b['packets']} packets, a controller that answers at once)",
            "", "| | p50 / p99 / max [ms] |", "|---|---|",
            f"| in process (the core) | {_ms(b['core_reply_s'])} |",
            f"| over UDP: the bridge's reply | {_ms(b['udp_bridge_reply_s'])} |",
            f"| over UDP: the round trip on 127.0.0.1 | {_ms(b['udp_round_trip_s'])} |", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    """Runs the benchmark (or renders a previous run) and writes its tables."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--target-minutes", type=float, default=10.0,
                   help="simulated minutes of each target run (0: none)")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated seconds per impairment case (default: the whole path)")
    p.add_argument("--cases", default=None,
                   help="only these impairment cases, comma-separated (default all; 'none')")
    p.add_argument("--packets", type=int, default=5000, help="packets for the bridge alone")
    p.add_argument("--rearm-after", type=float, default=0.2,
                   help="the operator re-arms this long after a hold [s]")
    p.add_argument("--smoke", action="store_true",
                   help="a few seconds of each part, written into a temporary folder (the "
                   "CI's check that the script runs)")
    p.add_argument("--json", type=Path, default=None,
                   help="default benchmarks/hardware_latency.json (--smoke: a temp folder)")
    p.add_argument("--md", type=Path, default=None, help="default beside the json")
    p.add_argument("--render", type=Path, default=None,
                   help="only render the tables from this json")
    args = p.parse_args(argv)
    if args.smoke:
        args.target_minutes, args.duration, args.packets = 0.02, 0.3, 200
        args.cases = args.cases or "clean"
        folder = Path(tempfile.mkdtemp(prefix="hardware-latency-smoke-"))
        args.json = args.json or folder / "hardware_latency.json"
    json_path = args.json or HERE / "hardware_latency.json"
    md_path = args.md or json_path.with_suffix(".md")
    if args.render is not None:
        results = json.loads(args.render.read_text())
    else:
        names = (None if args.cases is None else
                 [] if args.cases == "none" else [c.strip() for c in args.cases.split(",")])
        targets = Targets(args.target_minutes, args.rearm_after) if args.target_minutes > 0 \
            else []
        loopback = Impairments(args.duration, args.rearm_after, names) if names != [] else []
        for row in targets + loopback:
            row.pop("metrics", None)
        results = StrictJson({
            "duration": ("the whole path" if args.duration is None
                         else f"{args.duration:g} s simulated"),
            "rearm_after_s": args.rearm_after, "targets": targets, "loopback": loopback,
            "bridge_alone": BridgeAlone(args.packets), "load_average": os.getloadavg(),
            "machine": {"cpus": os.cpu_count()}, "command": REGENERATE})
        WriteText(json_path, json.dumps(results, indent=1) + "\n")
    WriteText(md_path, Render(results))
    print(f"wrote {md_path}" + ("" if args.render else f" and {json_path}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
