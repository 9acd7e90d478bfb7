"""``grinding-sim --hardware-loopback``: the hardware chain, end to end, without hardware.

controller (LCM station) -> LCM -> ``grinding-fri-bridge`` core -> FRI 1.x UDP
on 127.0.0.1 -> simulated KRC (the simulated cell) -> and back.

Threads and clocks. One process: the simulated KRC runs in the calling
thread; the bridge's UDP loop in a second thread; the controller runs inside
the bridge's LCM wait (both share one in-process bus, ``hardware.lcm_url``,
memq by default), so each status is answered by the command computed from
it. The KRC steps in lockstep with the answers (``grinding.simulated_krc``)
and is the bridge's clock for packet gaps, so the run is deterministic and
independent of the machine's speed; its wall time shows what the chain
costs.

Outputs: the same files as the direct simulation (``metrics.json`` from the
simulated KRC's ground truth and the controller's signals, ``log.npz``, the
figures, ``replay.html``), plus ``lcm.log`` (every LCM message, for
``grinding-replay``) and ``scenario.yaml``. ``metrics.json`` adds the
chain's figures: bridge replies, holds, lost packets, reply latency (packet
in to reply out, the in-process controller tick included), controller tick
time and the KRC's UDP round trip (p50, p99), and the KRC's misses.
"""

from __future__ import annotations

import copy
import math
import threading
import time
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat

from diagrams.grinding_run import LOGGED, MakeLog, RunMetrics, WriteRunOutputs
from diagrams.lcm_loop import LcmControllerLoop, WriteMetrics
from grinding.fri_bridge import BridgeConfig, FriBridgeCore, FriBridgeUdp
from grinding.scenario import Scenario, validate
from grinding.simulated_krc import SimulatedKrc

# The ground truth the KRC's cell logs (the station's rows of LOGGED).
KRC_LOGGED = tuple((port, size) for system, port, size in LOGGED if system == "station")

# Metrics compared with the direct simulation, and how ("abs": within 1 N).
COMPARED = {
    "first_contact_time_s": "rel", "impact_time_s": "rel", "contact_force_max_N": "rel",
    "impact_overshoot_N": "abs", "force_error_rms_N": "abs", "force_error_max_N": "abs",
    "path_error_rms_mm": "rel", "path_error_max_mm": "rel", "free_space_error_max_mm": "rel",
    "wrist_torque_max_Nm": "rel", "zmp_inside_fraction": "rel",
}


def CompareMetrics(direct: dict, loopback: dict, rel: float = 0.10,
                   abs_N: float = 1.0) -> dict[str, tuple[float, float, bool]]:
    """Per metric: (direct, loopback, within bounds).

    Relative metrics must agree within ``rel`` (of the direct value); the
    force errors and the impact overshoot within ``abs_N`` newtons.
    """
    out = {}
    for key, how in COMPARED.items():
        a, b = float(direct.get(key, math.nan)), float(loopback.get(key, math.nan))
        if not (math.isfinite(a) and math.isfinite(b)):
            ok = math.isnan(a) and math.isnan(b)
        elif how == "abs":
            ok = abs(b - a) <= abs_N
        else:
            ok = abs(b - a) <= rel * abs(a) + 1e-12
        out[key] = (a, b, ok)
    return out


def P50P99(values: list[float]) -> tuple[float, float]:
    """The 50th and 99th percentiles of ``values`` (NaN, NaN if empty)."""
    if not values:
        return math.nan, math.nan
    p50, p99 = np.percentile(np.asarray(values), [50, 99])
    return float(p50), float(p99)


def RunHardwareLoopback(
    scenario: Scenario,
    out_dir: Path | None = None,
    meshcat: Meshcat | None = None,
    replay: bool = True,
    figures: bool = True,
    progress: bool = True,
    duration_s: float | None = None,
    controller: str = "smooth",
) -> tuple[dict, dict]:
    """Runs the scenario through the whole hardware chain (see the module doc).

    Args: as ``diagrams.grinding_run.RunScenario``.

    Returns:
        (metrics, log).

    Raises:
        ScenarioError: If the scenario's timing does not suit the LCM
            interface (e.g. the control period is no multiple of the FRI cycle).
    """
    from pydrake.lcm import DrakeLcm

    from grinding.lcm_log import StartRunRecording

    scenario = copy.deepcopy(scenario)
    scenario.hardware.interface = "lcm"
    validate(scenario)
    if replay and meshcat is None and out_dir is not None:
        meshcat = Meshcat()
    lcm = DrakeLcm(scenario.hardware.lcm_url)
    out_dir = Path(out_dir) if out_dir is not None else None
    recorder = StartRunRecording(lcm, out_dir, scenario)
    runner = LcmControllerLoop(scenario, lcm, duration_s, controller)
    end = runner.end_s
    # The bridge's clock is the KRC's simulated time (``krc`` is bound below).
    core = FriBridgeCore(BridgeConfig.FromScenario(scenario), lcm, clock=lambda: krc.time_s)
    udp = FriBridgeUdp(core, "127.0.0.1", 0, silence_timeout_s=1.0)
    krc = SimulatedKrc(scenario, udp.address, meshcat, logged=KRC_LOGGED)
    stop = threading.Event()
    bridge_error: list[str] = []

    def serve() -> None:
        try:
            udp.Serve(stop)
        except Exception as e:  # noqa: BLE001 (reported as the run's failure)
            bridge_error.append(f"bridge: {type(e).__name__}: {e}")
            stop.set()

    thread = threading.Thread(target=serve, name="fri-bridge", daemon=True)
    if meshcat is not None and replay:
        meshcat.StartRecording(set_visualizations_while_recording=False)
    wall_start = time.perf_counter()
    thread.start()
    failure = None
    try:
        krc.Run(end, progress=progress, stop=stop)
    except RuntimeError as e:  # a diverging simulation: keep what was logged
        failure = str(e).splitlines()[0]
    finally:
        wall = time.perf_counter() - wall_start
        stop.set()
        thread.join(timeout=5.0)
        udp.Close()
        krc.Close()
        if recorder is not None:
            recorder.Close()
    failure = (failure or (bridge_error[0] if bridge_error else None) or runner.failure
               or krc.failure or core.hold_reason)

    truth, t_krc = krc.Log()
    signals, t_ctrl = runner.Log()
    n = min(t_krc.size, t_ctrl.size)
    if n and not np.allclose(t_krc[:n], t_ctrl[:n], atol=1e-9):
        raise RuntimeError("loopback: the KRC's and the controller's logs are not aligned")
    if n:
        raw = {k: v[:n] for k, v in signals.items()}
        raw.update({k: v[:n] for k, v in truth.items()})
        log = MakeLog(raw, t_krc[:n], scenario)
        metrics = RunMetrics(log, scenario, runner.loop.path, krc.time_s, wall, failure)
    else:  # the controller failed before its first tick was logged
        log = {}
        metrics = {"sim_time_s": krc.time_s, "wall_time_s": wall, "completed": False,
                   "failure": failure or "nothing was logged"}
    latency = P50P99(core.stats.latencies_s)
    tick = P50P99(runner.tick_s)
    round_trip = P50P99(krc.reply_latencies_s)
    metrics.update({
        "hardware_loopback": True,
        "fri_cycle_s": scenario.hardware.fri_cycle_s,
        "bridge_replies": core.stats.replies, "bridge_lost_packets": core.stats.lost,
        "bridge_holds": sum(e.startswith("hold") for _, e in core.events),
        "bridge_final_state": core.state.name,
        "bridge_reply_latency_p50_s": latency[0], "bridge_reply_latency_p99_s": latency[1],
        "controller_tick_p50_s": tick[0], "controller_tick_p99_s": tick[1],
        "krc_cycles": krc.cycles, "krc_misses": krc.misses,
        "krc_round_trip_p50_s": round_trip[0], "krc_round_trip_p99_s": round_trip[1],
        "lcm_messages_logged": recorder.count if recorder is not None else 0,
    })
    if out_dir is not None and not log:
        WriteMetrics(out_dir, metrics)
    elif out_dir is not None:
        WriteRunOutputs(out_dir, metrics, log, figures)
        if meshcat is not None and replay:
            meshcat.StopRecording()
            meshcat.PublishRecording()
            (out_dir / "replay.html").write_text(meshcat.StaticHtml())
    return metrics, log
