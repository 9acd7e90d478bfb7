"""Runs on the hardware path, and what they write: a real arm, a replay, the loopback.

``RunOnLcm`` commands a real arm through a bridge over LCM; ``ReplayLog``
feeds a recorded LCM log through the controller offline; and
``RunHardwareLoopback`` runs the whole chain against a simulated KRC
(``grinding.diagrams.hardware_loopback``). Each writes what a direct
simulation writes (``grinding.evaluation.run``), from what the LCM side sees.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
from drake import lcmt_iiwa_command
from pydrake.geometry import Meshcat
from pydrake.lcm import DrakeLcm

from grinding.config import Scenario, ScenarioError
from grinding.diagrams.hardware_loopback import HardwareLoopback
from grinding.diagrams.lcm_loop import FrozenGc, LcmControllerLoop
from grinding.evaluation.metrics import P50P99, WriteStrictJson
from grinding.evaluation.run import MakeLog, RunMetrics, WriteRunOutputs
from grinding.hardware.lcm_log import ReadLcmLog, StartRunRecording
from grinding.model.cell_model import WallFacePose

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


def MakeMeasuredLog(raw: dict[str, np.ndarray], t: np.ndarray, scenario: Scenario) -> dict:
    """The figures' log from what the LCM side sees (no ground truth).

    Stand-ins for the simulation's truth: the disc's position and velocity
    are the controller's (kinematics of the measured joints); the contact
    force is the measured normal force F_normal along the wall normal; the
    contact centroid, the process force and hence the ZMP are unknown (NaN).
    """
    n_W = WallFacePose(scenario.wall).rotation().matrix()[:, 2]
    nan3 = np.full((t.size, 3), np.nan)
    full = dict(raw)
    full["true_disc_position_W"] = raw["p_disc_W"]
    full["true_contact_force_W"] = np.outer(raw["F_normal"], n_W)
    full["true_contact_centroid_W"] = nan3
    full["true_process_force_W"] = nan3
    full["true_tool_axis_W"] = nan3
    return MakeLog(full, t, scenario)


def MeasuredMetrics(log: dict, scenario: Scenario, path, sim_time: float, wall: float,
                    failure: str | None) -> dict:
    """``RunMetrics`` of a measured log; what needs ground truth is NaN."""
    metrics = RunMetrics(log, scenario, path, sim_time, wall, failure)
    metrics["zmp_inside_fraction"] = math.nan
    metrics["ground_truth"] = False
    return metrics


def WriteMetrics(out_dir: Path, metrics: dict) -> None:
    """Writes metrics.json alone (strict JSON: NaN as null), for a run with no log."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    WriteStrictJson(out_dir / "metrics.json", metrics)


def RunOnLcm(scenario: Scenario, out_dir: Path | None, lcm=None,
             status_timeout_s: float = 5.0, figures: bool = True,
             progress: bool = True, controller: str = "smooth") -> tuple[dict, dict]:
    """Runs the controller against a bridge (a real arm) over LCM.

    Waits for status messages on ``hardware.lcm_url``, commands until the
    path's end, records the bus to ``lcm.log`` and writes ``scenario.yaml``,
    metrics.json, log.npz and the figures from the measured data.

    Args:
        scenario: A validated scenario with ``hardware.interface: lcm``.
        out_dir: Output folder (None: nothing written).
        lcm: The bus; default a DrakeLcm on ``hardware.lcm_url``.
        status_timeout_s: Stop if no status arrives for this long [s].
        figures: Write the figures.
        progress: Print the controller's progress on stderr.
        controller: The controller diagram's name.

    Returns:
        (metrics, log).
    """
    url = scenario.hardware.lcm_url
    if lcm is None and url.startswith("memq"):
        raise ScenarioError(
            f"scenario field 'hardware.lcm_url': {url} stays inside this process, where no "
            "bridge runs; use a URL the bridge uses too (e.g. udpm://...)")
    lcm = lcm if lcm is not None else DrakeLcm(url)
    out_dir = Path(out_dir) if out_dir is not None else None
    recorder = StartRunRecording(lcm, out_dir, scenario)
    runner = LcmControllerLoop(scenario, lcm, controller=controller, progress=progress)
    failure = None
    start = last = time.monotonic()
    try:
        with FrozenGc():
            while not runner.done:
                if lcm.HandleSubscriptions(10):
                    last = time.monotonic()
                elif time.monotonic() - last > status_timeout_s:
                    failure = (f"no status message on {scenario.hardware.status_channel} for "
                               f"{status_timeout_s:g} s")
                    break
    finally:
        if recorder is not None:
            recorder.Close()
    wall = time.monotonic() - start
    failure = runner.failure or failure
    raw, t = runner.Log()
    if t.size == 0:
        metrics = {"completed": False, "failure": failure or "no status message",
                   "statuses": runner.statuses}
        if out_dir is not None:
            WriteMetrics(out_dir, metrics)
        return metrics, {}
    log = MakeMeasuredLog(raw, t, scenario)
    metrics = MeasuredMetrics(log, scenario, runner.loop.path, runner.time_s, wall, failure)
    if out_dir is not None:
        WriteRunOutputs(out_dir, metrics, log, figures)
    return metrics, log


def ReplayLog(scenario: Scenario, log_path: Path, out_dir: Path | None,
              figures: bool = True, controller: str = "smooth") -> tuple[dict, dict]:
    """Replays a recorded LCM log through the controller, offline.

    Every recorded message except the commands is published again, in the
    recorded order, on an in-process bus; the controller answers the
    statuses as it did in the run. Its commands are compared with the
    recorded ones of the same ``utime``.

    Returns:
        (metrics, log): the measured metrics plus ``replay_statuses``,
        ``replay_commands_compared``, ``replay_command_max_diff`` and
        ``replay_commands_match``.

    Raises:
        ValueError: If the log holds no status message for the scenario's
            status channel.
    """
    h = scenario.hardware
    lcm = DrakeLcm("memq://")
    runner = LcmControllerLoop(scenario, lcm, duration_s=math.inf, controller=controller)
    replayed: dict[int, np.ndarray] = {}

    def on_command(data: bytes) -> None:
        msg = lcmt_iiwa_command.decode(data)
        replayed[msg.utime] = np.concatenate([msg.joint_position, msg.joint_torque])

    lcm.Subscribe(h.command_channel, on_command)
    recorded: dict[int, np.ndarray] = {}
    statuses = 0
    start = time.monotonic()
    with FrozenGc():
        for _, channel, data in ReadLcmLog(log_path):
            if channel == h.command_channel:
                msg = lcmt_iiwa_command.decode(data)
                recorded[msg.utime] = np.concatenate([msg.joint_position, msg.joint_torque])
                continue
            statuses += channel == h.status_channel
            lcm.Publish(channel, data)
            while lcm.HandleSubscriptions(0):
                pass
    if statuses == 0:
        raise ValueError(f"{log_path} holds no message on {h.status_channel}")
    common = sorted(set(recorded) & set(replayed))
    diff = max((float(np.max(np.abs(recorded[u] - replayed[u]))) for u in common),
               default=math.nan)
    raw, t = runner.Log()
    if t.size:
        log = MakeMeasuredLog(raw, t, scenario)
        metrics = MeasuredMetrics(log, scenario, runner.loop.path, runner.time_s,
                                  time.monotonic() - start, runner.failure)
    else:  # the controller failed at once
        log, metrics = {}, {"completed": False, "failure": runner.failure}
    metrics.update({
        "replay_statuses": statuses, "replay_commands_compared": len(common),
        "replay_command_max_diff": diff,
        "replay_commands_match": bool(common) and diff <= 1e-9 and runner.failure is None,
    })
    if out_dir is not None and log:
        WriteRunOutputs(Path(out_dir), metrics, log, figures)
    elif out_dir is not None:
        WriteMetrics(out_dir, metrics)
    return metrics, log


def RunHardwareLoopback(
    scenario: Scenario,
    out_dir: Path | None = None,
    *,
    meshcat: Meshcat | None = None,
    replay: bool = True,
    figures: bool = True,
    progress: bool = True,
    duration_s: float | None = None,
    controller: str = "smooth",
) -> tuple[dict, dict]:
    """Runs the scenario through the whole hardware chain (``HardwareLoopback``).

    Args: as ``grinding.evaluation.run.RunScenario``.

    Outputs: the same files as the direct simulation (``metrics.json`` from the
    simulated KRC's ground truth and the controller's signals, ``log.npz``, the
    figures, ``replay.html``), plus ``lcm.log`` (every LCM message, for
    ``grinding-replay``) and ``scenario.yaml``. ``metrics.json`` adds the
    chain's figures: bridge replies, holds, lost packets, reply latency (packet
    in to reply out, the in-process controller tick included), controller tick
    time and the KRC's UDP round trip (p50, p99), and the KRC's misses.

    Returns:
        (metrics, log).

    Raises:
        ScenarioError: If the scenario's timing does not suit the LCM interface.
    """
    if replay and meshcat is None and out_dir is not None:
        meshcat = Meshcat()
    chain = HardwareLoopback(scenario, meshcat, duration_s, controller, progress=progress)
    scenario = chain.scenario
    out_dir = Path(out_dir) if out_dir is not None else None
    recorder = StartRunRecording(chain.lcm, out_dir, scenario)
    if meshcat is not None and replay:
        meshcat.StartRecording(set_visualizations_while_recording=False)
    try:
        with FrozenGc():
            failure, wall = chain.Run()
    finally:
        if recorder is not None:
            recorder.Close()
    runner, krc, core = chain.runner, chain.krc, chain.core
    truth, t_krc = krc.Log()
    signals, t_ctrl = runner.Log()
    if t_ctrl.size:  # the controller's log starts at its first tick's sample (ReadLog)
        keep = t_krc >= t_ctrl[0] - 1e-9
        truth, t_krc = {k: v[keep] for k, v in truth.items()}, t_krc[keep]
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
        "controller_tick_max_s": max(runner.tick_s, default=math.nan),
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
