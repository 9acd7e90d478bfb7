"""Benchmark: what the hardware chain costs per FRI cycle, and the margins left.

    python3 benchmarks/hardware_latency.py [--duration S] [--packets N] [--json FILE]

1. The lockstep loopback (``grinding.diagrams.hardware_loopback``: controller -> LCM
   memq -> bridge -> FRI UDP 127.0.0.1 -> simulated KRC) on the ``Short``
   scenario (camera off, noise on), for ``--duration`` s of simulated time
   (default 8 s: the approach, the impact and the dwell on the wall), at
   500 Hz control with a 2 ms FRI cycle (the paper) and at 1 kHz with 1 ms,
   Python's cyclic GC frozen after the setup (``FrozenGc``). Per FRI cycle
   (p50, p99, and the controller tick's maximum):
   - controller tick: the controller diagram's work for one status
     (``LcmControllerLoop``: advance to the status time, the tick's updates,
     the command publish);
   - bridge reply latency: measurement packet in -> command packet out, the
     in-process controller tick included (the bridge waits for the command
     answering the packet);
   - KRC round trip: UDP send -> answer received, as the KRC sees it.
2. The bridge alone, with a controller that answers at once (no diagram):
   its reply latency in process (the core) and over UDP 127.0.0.1.

The margin is the FRI cycle minus the p99: what a real KRC would have left
before the answer comes too late (FRI's quality counts late answers as
misses). Prints the figures (and writes them as JSON if asked); asserts
nothing.
"""

from __future__ import annotations

import argparse
import json
import socket
import threading
import time

import numpy as np
from drake import lcmt_iiwa_status
from pydrake.lcm import DrakeLcm

from grinding.config import LoadScenario
from grinding.evaluation.bench import HardwareTicks
from grinding.evaluation.metrics import P50P99
from grinding.hardware import fri_packets as fri
from grinding.hardware.fri_bridge import BridgeConfig, FriBridgeCore, FriBridgeUdp
from grinding.hardware.lcm_messages import MakeCommand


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


def BridgeAlone(packets: int) -> dict:
    """The bridge's own reply latency, in process and over UDP."""
    s = LoadScenario(name="Short")
    config = BridgeConfig.FromScenario(s)
    q = np.radians(s.robot.initial_q_deg)
    out = {}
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
            times = []
            for k in range(packets):
                clock["t"] = k * config.cycle_s
                start = time.perf_counter()
                core.OnMeasurement(_Measurement(k, q))
                times.append(time.perf_counter() - start)
            out["core_reply_s"] = P50P99(times)
            continue
        udp = FriBridgeUdp(core, "127.0.0.1", 0, silence_timeout_s=1.0)
        stop = threading.Event()
        thread = threading.Thread(target=udp.Serve, args=(stop,), daemon=True)
        thread.start()
        krc = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        krc.bind(("127.0.0.1", 0))
        krc.connect(udp.address)
        krc.settimeout(1.0)
        times = []
        for k in range(packets):
            clock["t"] = k * config.cycle_s
            start = time.perf_counter()
            krc.send(_Measurement(k, q))
            krc.recv(4096)
            times.append(time.perf_counter() - start)
        stop.set()
        thread.join(timeout=5)
        udp.Close()
        krc.close()
        out["udp_round_trip_s"] = P50P99(times)
        out["udp_bridge_reply_s"] = P50P99(core.stats.latencies_s)
    return out


def _ms(pair) -> str:
    return f"{1000 * pair[0]:6.3f} / {1000 * pair[1]:6.3f}"


def main(argv=None) -> int:
    """Runs the benchmark and prints its figures."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=8.0, help="simulated seconds per run")
    p.add_argument("--packets", type=int, default=5000, help="packets for the bridge alone")
    p.add_argument("--json", default=None, help="also write the figures to this file")
    args = p.parse_args(argv)
    results = {"loopback": [HardwareTicks(500.0, 0.002, args.duration),
                            HardwareTicks(1000.0, 0.001, args.duration)],
               "bridge_alone": BridgeAlone(args.packets)}
    print(f"Short scenario, {args.duration:g} s simulated, lockstep loopback "
          "(p50 / p99 per FRI cycle, ms; margin = cycle - p99, or - max)")
    for r in results["loopback"]:
        cycle_ms = 1000 * r["fri_cycle_s"]
        print(f"\n{r['rate_hz']:.0f} Hz control, {cycle_ms:g} ms FRI cycle: {r['cycles']} cycles, "
              f"{r['misses']} misses, {r['holds']} holds, {r['realtime_factor']:.2f}x real time")
        for key, label in (("controller_tick_s", "controller tick"),
                           ("bridge_reply_s", "bridge reply (tick included)"),
                           ("krc_round_trip_s", "KRC UDP round trip")):
            margin = cycle_ms - 1000 * r[key][1]
            print(f"  {label:30s} {_ms(r[key])}   margin {margin:+7.3f}")
        print(f"  {'controller tick max':30s} {1000 * r['controller_tick_max_s']:6.3f}   margin "
              f"{cycle_ms - 1000 * r['controller_tick_max_s']:+7.3f}")
    b = results["bridge_alone"]
    print(f"\nbridge alone ({args.packets} packets, answered at once):")
    print(f"  {'in process (core)':30s} {_ms(b['core_reply_s'])}")
    print(f"  {'UDP: bridge reply':30s} {_ms(b['udp_bridge_reply_s'])}")
    print(f"  {'UDP: round trip 127.0.0.1':30s} {_ms(b['udp_round_trip_s'])}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
