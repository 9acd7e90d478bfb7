"""Benchmark: the hardware chain under packet loss and jitter, and what a cycle costs.

    python3 benchmarks/hardware_latency.py [--duration S] [--packets N] [--rearm-after S]
    python3 benchmarks/hardware_latency.py --render benchmarks/hardware_latency.json

1. The lockstep loopback (``grinding.diagrams.hardware_loopback``: controller ->
   LCM memq -> bridge -> FRI UDP 127.0.0.1 -> simulated KRC) on the ``Short``
   scenario (camera off, sensor noise on), over its whole path, at 500 Hz
   control with a 2 ms FRI cycle (the paper) and at 1 kHz with 1 ms, with
   the link between the KRC and the bridge impaired on 127.0.0.1
   (``grinding.hardware.simulated_krc.LinkImpairment``, the KRC's ``inject``
   hook): clean; 1 % and 5 % of the packets lost at random; bursts of 10
   consecutive packets lost every 2 s; every packet delayed by a uniform
   0-1 ms (a real sleep); and, clean again, with the garbage collector not
   frozen (the A/B of ``FrozenGc``).

   A lost packet is a miss for the KRC (its FRI quality: OK up to 2 % in the
   last 100 cycles, BAD up to 10 %); the bridge holds below OK and after
   ``hardware.max_missed_cycles`` (5) lost in a row. An operator re-arms the
   bridge ``--rearm-after`` seconds after each hold (SIGUSR1 on the real
   bridge); it arms again once the link is healthy: a hold recovered. The
   controller is not told of the hold: the path completes only if its own
   supervisor did not stop it meanwhile (the table names its trips).

   Per case: the controller tick, the bridge's reply latency (packet in ->
   reply out, the in-process tick included) and the KRC's round trip (send ->
   answer, the injected delay included), each p50 / p99 / max; the KRC's
   misses and answers later than one cycle (which a real KRC, not waiting,
   counts as misses); holds latched and recovered, the time spent not
   armed; the force error while grinding (filtered normal force - F_d, rms /
   max); whether the path completed.
2. The bridge alone, with a controller that answers at once (no diagram):
   its reply latency in process (the core) and over UDP 127.0.0.1.

Writes ``benchmarks/hardware_latency.json`` (every number) and
``hardware_latency.md`` (the tables). Timing on a shared machine is an upper
bound; asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import socket
import threading
import time
from pathlib import Path

import numpy as np
from drake import lcmt_iiwa_status
from pydrake.lcm import DrakeLcm

from grinding.config import LoadScenario
from grinding.config.outputs import WriteText
from grinding.evaluation.hardware_runs import RunHardwareLoopback
from grinding.evaluation.metrics import StrictJson
from grinding.hardware import fri_packets as fri
from grinding.hardware.fri_bridge import BridgeConfig, BridgeState, FriBridgeCore, FriBridgeUdp
from grinding.hardware.lcm_messages import MakeCommand
from grinding.hardware.simulated_krc import LinkImpairment
from grinding.hardware.timing import GcPauses, LatencyHistogram
from grinding.model.kinematics import StartPose

HERE = Path(__file__).resolve().parent
RATES = ((500.0, 0.002), (1000.0, 0.001))


def Cases(cycle_s: float) -> list[tuple[str, dict, bool]]:
    """(name, LinkImpairment arguments, GC frozen) of each case."""
    return [
        ("clean", {}, True),
        ("1 % loss", {"loss": 0.01, "seed": 1}, True),
        ("5 % loss", {"loss": 0.05, "seed": 2}, True),
        ("bursts of 10", {"burst_length": 10, "burst_every": round(2.0 / cycle_s)}, True),
        ("1 ms jitter", {"jitter_s": 0.001, "seed": 3}, True),
        ("clean, GC not frozen", {}, False),
    ]


class Operator:
    """Re-arms the bridge ``rearm_after_s`` of KRC time after each hold, and counts
    the cycles spent not armed once it first armed."""

    def __init__(self, rearm_after_s: float):
        self.rearm_after_s = rearm_after_s
        self.held_since: float | None = None
        self.rearms = 0
        self.not_armed_cycles = 0

    def __call__(self, chain, cycle: int) -> None:
        core = chain.core
        if core.stats.arms and core.state != BridgeState.ARMED:
            self.not_armed_cycles += 1
        if core.state != BridgeState.HOLD:
            self.held_since = None
        elif self.held_since is None:
            self.held_since = chain.krc.time_s
        elif chain.krc.time_s - self.held_since >= self.rearm_after_s:
            core.Rearm()
            self.rearms += 1
            self.held_since = None


def Loopback(rate_hz: float, cycle_s: float, name: str, link: dict, freeze_gc: bool,
             rearm_after_s: float, duration_s: float | None) -> dict:
    """One case's figures."""
    s = LoadScenario(name="Short", overrides=[
        "camera.enabled=false", f"control.rate_hz={rate_hz}",
        f"hardware.fri_cycle_s={cycle_s}", f"plant.time_step={min(cycle_s, 0.002)}"])
    impairment = LinkImpairment(**link)
    operator = Operator(rearm_after_s)
    events: list = []

    def on_cycle(chain, k):
        operator(chain, k)
        if k == 0:
            events.append(chain.core.events)

    def on_cycle_first(chain, k):
        if k == 0:
            pauses.Take()  # from the first cycle on: not the set-up's, nor the freeze's
        on_cycle(chain, k)

    pauses = GcPauses()
    try:
        m, _ = RunHardwareLoopback(s, None, replay=False, figures=False, progress=False,
                                   duration_s=duration_s, inject=impairment,
                                   on_cycle=on_cycle_first, freeze_gc=freeze_gc)
        gc_pauses = pauses.Take()
    finally:
        pauses.Close()
    holds = [e for _, e in events[0] if e.startswith("hold")] if events else []
    return {
        "case": name, "rate_hz": rate_hz, "fri_cycle_s": cycle_s, "link": link,
        "gc_frozen": freeze_gc, "cycles": m["krc_cycles"], "dropped": impairment.dropped,
        "injected_delay": impairment.delay.Summary(), "krc_misses": m["krc_misses"],
        "krc_late_answers": m["krc_late_answers"], "bridge_lost": m["bridge_lost_packets"],
        "holds": m["bridge_holds"], "recovered": m["bridge_arms"] - 1 if m["bridge_arms"] else 0,
        "rearms": operator.rearms, "not_armed_s": operator.not_armed_cycles * cycle_s,
        "hold_reasons": sorted({h.split(": ", 1)[1].split(" (")[0] for h in holds}),
        "final_state": m["bridge_final_state"],
        "controller_tick_s": [m[f"controller_tick_{q}_s"] for q in ("p50", "p99", "max")],
        "bridge_reply_s": [m[f"bridge_reply_latency_{q}_s"] for q in ("p50", "p99", "max")],
        "krc_round_trip_s": [m[f"krc_round_trip_{q}_s"] for q in ("p50", "p99", "max")],
        "force_error_rms_N": m.get("force_error_rms_N", math.nan),
        "force_error_max_N": m.get("force_error_max_N", math.nan),
        "gc_pauses": gc_pauses,
        "completed": m["completed"], "failure": m["failure"],
        "safety_stop": m.get("safety_stop"),
        "safety_trips": [t["reason"] for t in m.get("safety_trips", [])],
        "realtime_factor": m.get("realtime_factor", math.nan),
    }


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


def _Triple(h: LatencyHistogram) -> list[float]:
    s = h.Summary()
    return [s["p50_s"], s["p99_s"], s["max_s"]]


def BridgeAlone(packets: int) -> dict:
    """The bridge's own reply latency, in process and over UDP."""
    s = LoadScenario(name="Short")
    config = BridgeConfig.FromScenario(s)
    q = StartPose(s)
    out = {"packets": packets}
    for mode in ("core", "udp"):
        lcm = DrakeLcm("memq://")
        clock = {"t": 0.0}
        core = FriBridgeCore(config, lcm, clock=lambda c=clock: c["t"])

        def answer(data, lcm=lcm):
            msg = lcmt_iiwa_status.decode(data)
            lcm.Publish(config.command_channel, MakeCommand(
                msg.utime, msg.joint_position_measured, np.zeros(7)).encode())

        lcm.Subscribe(config.status_channel, answer)
        if mode == "core":
            times = LatencyHistogram()
            for k in range(packets):
                clock["t"] = k * config.cycle_s
                start = time.perf_counter()
                core.OnMeasurement(_Measurement(k, q))
                times.Add(time.perf_counter() - start)
            out["core_reply_s"] = _Triple(times)
            continue
        udp = FriBridgeUdp(core, "127.0.0.1", 0, silence_timeout_s=1.0)
        stop = threading.Event()
        thread = threading.Thread(target=udp.Serve, args=(stop,), daemon=True)
        thread.start()
        krc = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        krc.bind(("127.0.0.1", 0))
        krc.connect(udp.address)
        krc.settimeout(1.0)
        times = LatencyHistogram()
        for k in range(packets):
            clock["t"] = k * config.cycle_s
            start = time.perf_counter()
            krc.send(_Measurement(k, q))
            krc.recv(4096)
            times.Add(time.perf_counter() - start)
        stop.set()
        thread.join(timeout=5)
        udp.Close()
        krc.close()
        out["udp_round_trip_s"] = _Triple(times)
        out["udp_bridge_reply_s"] = _Triple(core.stats.latency)
    return out


def _ms(triple) -> str:
    return " / ".join("-" if x is None or not math.isfinite(x) else f"{1e3 * x:.2f}"
                      for x in triple)


def _Gc(pauses: dict) -> str:
    counts = "/".join(str(pauses[f"gen{g}"]["count"]) for g in range(3))
    longest = max(pauses[f"gen{g}"]["max_s"] for g in range(3))
    return f"{counts}, {1e3 * longest:.2f}"


def _num(x) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.2f}"


def Render(r: dict) -> str:
    """The tables (Markdown)."""
    lines = [
        "# The hardware chain under packet loss and jitter",
        "",
        "Generated by `benchmarks/hardware_latency.py` (every number in "
        "`hardware_latency.json`). The lockstep loopback (controller -> LCM memq -> FRI "
        "bridge -> UDP 127.0.0.1 -> simulated KRC) on `Short` (camera off, sensor noise on), "
        f"{r['duration']}, the link between the KRC and the bridge impaired on 127.0.0.1. "
        "Lost packets are misses for the KRC (quality OK up to 2 % of the last 100 cycles, "
        "BAD up to 10 %); the bridge holds below OK and after 5 lost in a row; an operator "
        f"re-arms it {r['rearm_after_s']:g} s after each hold, and it arms again once the "
        "link is healthy (recovered). Late answers: round trips longer than one FRI cycle "
        "(the lockstep KRC waits for them; a real one counts them as misses). Timing on a "
        f"shared 2-core machine (load average {r['load_average'][0]:.1f} at the end): upper "
        "bounds, to be measured again on a quiet machine.",
        "",
    ]
    for rate, _cycle in RATES:
        rows = [c for c in r["loopback"] if c["rate_hz"] == rate]
        if not rows:
            continue
        cycle_ms = 1e3 * rows[0]["fri_cycle_s"]
        lines += [
            f"## {rate:.0f} Hz control, {cycle_ms:g} ms FRI cycle", "",
            "| case | packets lost | KRC misses / late answers | holds latched / recovered "
            "| not armed [s] | controller tick p50 / p99 / max [ms] | bridge reply p50 / p99 "
            "/ max [ms] | KRC round trip p50 / p99 / max [ms] | GC pauses gen 0/1/2, "
            "longest [ms] | force error rms / max [N] | path completed |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for c in rows:
            completed = "yes" if c["completed"] else "no"
            if not c["completed"] and c["failure"]:
                completed += f" ({c['failure'].split(':')[0]})"
            elif not c["completed"] and c.get("safety_stop"):
                completed += f" (supervisor: {', '.join(dict.fromkeys(c['safety_trips']))})"
            lines.append(
                f"| {c['case']} | {c['dropped']} of {c['cycles']} | {c['krc_misses']} / "
                f"{c['krc_late_answers']} | {c['holds']} / {c['recovered']} | "
                f"{c['not_armed_s']:.2f} | {_ms(c['controller_tick_s'])} | "
                f"{_ms(c['bridge_reply_s'])} | {_ms(c['krc_round_trip_s'])} | "
                f"{_Gc(c['gc_pauses'])} | "
                f"{_num(c['force_error_rms_N'])} / {_num(c['force_error_max_N'])} | "
                f"{completed} |")
        reasons = sorted({reason for c in rows for reason in c["hold_reasons"]})
        if reasons:
            lines += ["", "Holds latched for: " + "; ".join(reasons) + ". Force error \"-\": "
                      "the run never reached the grinding (t_impact + w + 0.5 s)."]
        lines.append("")
    b = r["bridge_alone"]
    lines += [
        f"## The bridge alone ({b['packets']} packets, a controller that answers at once)", "",
        "| | p50 / p99 / max [ms] |", "|---|---|",
        f"| in process (the core) | {_ms(b['core_reply_s'])} |",
        f"| over UDP: the bridge's reply | {_ms(b['udp_bridge_reply_s'])} |",
        f"| over UDP: the round trip on 127.0.0.1 | {_ms(b['udp_round_trip_s'])} |",
        "",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    """Runs the benchmark (or renders a previous run) and writes its tables."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=None,
                   help="simulated seconds per case (default: the whole path)")
    p.add_argument("--packets", type=int, default=5000, help="packets for the bridge alone")
    p.add_argument("--rearm-after", type=float, default=0.2,
                   help="the operator re-arms this long after a hold [s]")
    p.add_argument("--json", type=Path, default=HERE / "hardware_latency.json")
    p.add_argument("--md", type=Path, default=HERE / "hardware_latency.md")
    p.add_argument("--render", type=Path, default=None,
                   help="only render the tables from this json")
    args = p.parse_args(argv)
    if args.render is not None:
        results = json.loads(args.render.read_text())
    else:
        loopback = []
        for rate, cycle in RATES:
            for name, link, freeze in Cases(cycle):
                case = Loopback(rate, cycle, name, link, freeze, args.rearm_after, args.duration)
                loopback.append(case)
                print(f"{rate:.0f} Hz, {name}: holds {case['holds']}, recovered "
                      f"{case['recovered']}, tick p50/p99/max {_ms(case['controller_tick_s'])} "
                      f"ms, completed {case['completed']}", flush=True)
        results = StrictJson({
            "duration": ("the whole path" if args.duration is None
                         else f"{args.duration:g} s simulated"),
            "rearm_after_s": args.rearm_after, "loopback": loopback,
            "bridge_alone": BridgeAlone(args.packets), "load_average": os.getloadavg()})
        WriteText(args.json, json.dumps(results, indent=1) + "\n")
    WriteText(args.md, Render(results))
    print(f"wrote {args.md}" + ("" if args.render else f" and {args.json}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
