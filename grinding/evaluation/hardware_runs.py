"""Runs on the hardware path, and what they write: a real arm, a replay, the loopbacks.

``RunOnLcm`` commands a real arm through a bridge over LCM; ``ReplayLog``
feeds a recorded LCM log through the controller offline;
``RunHardwareLoopback`` runs the whole chain in one process against a
lockstep simulated KRC (``grinding.diagrams.hardware_loopback``: deterministic);
``RunFreeRunningLoopback`` runs it in three processes against a free-running
one (``grinding.diagrams.free_running``: the deadlines of a real KRC). Each
writes what a direct simulation writes (``grinding.evaluation.run``), from
what the LCM side sees.
"""

from __future__ import annotations

import contextlib
import math
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from drake import lcmt_iiwa_command
from pydrake.geometry import Meshcat
from pydrake.lcm import DrakeLcm

from grinding.config import Scenario, ScenarioError
from grinding.diagrams.free_running import FreeRunningLoopback
from grinding.diagrams.hardware_loopback import HardwareLoopback
from grinding.diagrams.lcm_loop import LcmControllerLoop
from grinding.diagrams.meshcat_view import LocalMeshcat, SaveReplay, StartReplayRecording
from grinding.evaluation.metrics import WriteStrictJson
from grinding.evaluation.removal_map import EstimatedRemovalMap, RemovalLog
from grinding.evaluation.run import MakeLog, RunMetrics, StationRemoval, WriteRunOutputs
from grinding.hardware.latency import FrozenGc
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
    contact's wrench, the process force and hence the true centre of pressure
    are unknown (NaN). The zero-moment point from the F/T wrench (``zmp_ft_T``,
    as the paper computes it) is there. The removal map (and the drag's
    power) are estimated from the measured normal force, that point and the
    commanded path (grinding.evaluation.removal_map.EstimatedRemovalMap;
    ``removal_estimated`` true), unless ``removal.enabled`` is false.
    """
    n_W = WallFacePose(scenario.wall).rotation().matrix()[:, 2]
    nan3 = np.full((t.size, 3), np.nan)
    full = dict(raw)
    full["true_disc_position_W"] = raw["p_disc_W"]
    full["true_disc_velocity_W"] = raw["v_disc_W"]
    full["true_contact_force_W"] = np.outer(raw["F_normal"], n_W)
    for key in ("true_contact_moment_W", "true_contact_centroid_W", "true_process_force_W",
                "true_process_torque_W", "true_tool_axis_W", "true_tool_x_W"):
        full[key] = nan3
    log = MakeLog(full, t, scenario)
    if scenario.removal.enabled and t.size:
        depth, power = EstimatedRemovalMap(scenario, t, log["F_raw"], log["zmp_ft_T"],
                                           log["r_d"], log["r_d_dot"])
        log.update(RemovalLog(scenario, depth, 0.0, estimated=True), process_power_W=power)
    return log


def MeasuredMetrics(log: dict, scenario: Scenario, path, sim_time: float, wall: float,
                    failure: str | None) -> dict:
    """``RunMetrics`` of a measured log; what needs ground truth is NaN."""
    metrics = RunMetrics(log, scenario, path, sim_time, wall, failure)
    metrics["zmp_inside_fraction"] = metrics["cop_max_offset_mm"] = math.nan
    metrics["ground_truth"] = False
    return metrics


def WriteMetrics(out_dir: Path, metrics: dict) -> None:
    """Writes metrics.json alone (strict JSON: NaN as null), for a run with no log."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    WriteStrictJson(out_dir / "metrics.json", metrics)


class CommandChannelBusyError(ScenarioError):
    """Another controller commands on the command channel; this one did not start."""


class _SpoolDir:
    """Where a run's signal logs are spooled: ``out_dir/.signals`` (removed once
    log.npz is written; left behind if the run is cut short), or a temporary
    folder without ``out_dir``."""

    def __init__(self, out_dir: Path | None):
        self._temp = (tempfile.TemporaryDirectory(prefix="grinding-signals-")
                      if out_dir is None else None)
        self.path = Path(self._temp.name) if self._temp is not None else out_dir / ".signals"

    def Remove(self) -> None:
        if self._temp is not None:
            self._temp.cleanup()
        else:
            shutil.rmtree(self.path, ignore_errors=True)


def RunOnLcm(scenario: Scenario, out_dir: Path | None, lcm=None,
             status_timeout_s: float = 5.0, figures: bool = True,
             progress: bool = True, controller: str = "smooth",
             listen_s: float = 0.1, scenario_name: str = "run") -> tuple[dict, dict]:
    """Runs the controller against a bridge (a real arm) over LCM.

    Waits for status messages on ``hardware.lcm_url``, listens ``listen_s``
    of status time for another controller's commands (refusing to start if
    it hears one), commands until the path's end, records the bus to
    ``lcm.log`` and writes ``scenario.yaml``, metrics.json, log.npz and the
    figures from the measured data. The signals are spooled to disk as the
    run goes (``out_dir/.signals`` until log.npz is written), and the garbage
    collector is frozen around the loop (``FrozenGc``).

    Args:
        scenario: A validated scenario with ``hardware.interface: lcm``.
        out_dir: Output folder (None: nothing written).
        lcm: The bus; default a DrakeLcm on ``hardware.lcm_url``.
        status_timeout_s: Stop if no status arrives for this long [s].
        figures: Write the figures.
        progress: Print the controller's progress on stderr.
        controller: The controller diagram's name.
        listen_s: Status time to listen before the first command [s].
        scenario_name: The name under which ``scenario.yaml`` holds the scenario.

    Returns:
        (metrics, log); metrics also hold ``scenario_name`` and ``controller``.

    Raises:
        CommandChannelBusyError: If another controller's command was heard
            before this one's first (only scenario.yaml and lcm.log, what
            was heard, are written).
    """
    url = scenario.hardware.lcm_url
    if lcm is None and url.startswith("memq"):  # (the loader refused any URL off this machine
        # unless hardware.allow_network_lcm)
        raise ScenarioError(
            f"scenario field 'hardware.lcm_url': {url} stays inside this process, where no "
            "bridge runs; use a URL the bridge uses too (e.g. udpm://...)")
    lcm = lcm if lcm is not None else DrakeLcm(url)
    out_dir = Path(out_dir) if out_dir is not None else None
    recorder = StartRunRecording(lcm, out_dir, scenario, scenario_name)
    spool = _SpoolDir(out_dir)
    runner = LcmControllerLoop(scenario, lcm, controller=controller, listen_s=listen_s,
                               spool_dir=spool.path, progress=progress)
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
    if runner.refused is not None:
        runner.spool.Close()
        spool.Remove()
        raise CommandChannelBusyError(
            f"scenario field 'hardware.command_channel': {runner.refused}")
    wall = time.monotonic() - start
    failure = runner.failure or failure
    raw, t = runner.Log()
    runner.spool.Close()
    if t.size == 0:
        metrics = {"completed": False, "failure": failure or "no status message",
                   "statuses": runner.statuses, "scenario_name": scenario_name,
                   "controller": controller}
        if out_dir is not None:
            WriteMetrics(out_dir, metrics)
        spool.Remove()
        return metrics, {}
    log = MakeMeasuredLog(raw, t, scenario)
    metrics = MeasuredMetrics(log, scenario, runner.loop.path, runner.time_s, wall, failure)
    metrics.update(LatencyMetrics((("controller_tick", runner.tick),
                                   ("controller_tick_cpu", runner.tick_cpu))))
    metrics.update({"foreign_commands": runner.foreign_commands,
                    "scenario_name": scenario_name, "controller": controller})
    if out_dir is not None:
        WriteRunOutputs(out_dir, metrics, log, figures)
    spool.Remove()
    return metrics, log


def ReplayLog(scenario: Scenario, log_path: Path, out_dir: Path | None,
              figures: bool = True, controller: str = "smooth") -> tuple[dict, dict]:
    """Replays a recorded LCM log through the controller, offline.

    Every recorded message except the commands is published again, in the
    recorded order, on an in-process bus; the controller answers the
    statuses as it did in the run. Its commands are compared with the
    recorded ones of the same ``utime``.

    Returns:
        (metrics, log): the measured metrics plus ``controller``,
        ``replay_statuses``, ``replay_commands_compared``,
        ``replay_command_max_diff`` and ``replay_commands_match``.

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
        "controller": controller, "replay_statuses": statuses,
        "replay_commands_compared": len(common),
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
    inject: Callable | None = None,
    on_cycle: Callable[[HardwareLoopback, int], None] | None = None,
    freeze_gc: bool = True,
    scenario_name: str = "run",
) -> tuple[dict, dict]:
    """Runs the scenario through the whole hardware chain (``HardwareLoopback``).

    Args: as ``grinding.evaluation.run.RunScenario``, and
        inject: The simulated KRC's hook on each packet (e.g. a
            ``grinding.hardware.simulated_krc.LinkImpairment``).
        on_cycle: Called with (chain, cycle index) after each FRI cycle.
        freeze_gc: Freeze the garbage collector around the loop
            (``FrozenGc``); False: Python's default collections.
        scenario_name: The name under which ``scenario.yaml`` holds the scenario.

    The signals are spooled to disk as the run goes (``out_dir/.signals``
    until log.npz is written, or a temporary folder).

    Outputs: the same files as the direct simulation (``metrics.json`` from the
    simulated KRC's ground truth and the controller's signals, ``log.npz``, the
    figures, ``replay.html``), plus ``lcm.log`` (every LCM message, for
    ``grinding-replay``) and ``scenario.yaml``. ``metrics.json`` adds the
    chain's figures (``ChainMetrics``).

    Returns:
        (metrics, log).

    Raises:
        ScenarioError: If the scenario's timing does not suit the LCM interface.
    """
    live = meshcat is not None
    if replay and meshcat is None and out_dir is not None:
        meshcat = LocalMeshcat()
    out_dir = Path(out_dir) if out_dir is not None else None
    spool = _SpoolDir(out_dir)
    chain = HardwareLoopback(scenario, meshcat, duration_s, controller, inject=inject,
                             spool_dir=spool.path, progress=progress)
    scenario = chain.scenario
    recorder = StartRunRecording(chain.lcm, out_dir, scenario, scenario_name)
    if meshcat is not None and replay:
        StartReplayRecording(meshcat, live)
    try:
        with FrozenGc() if freeze_gc else contextlib.nullcontext():
            failure, wall = chain.Run(None if on_cycle is None else (lambda k: on_cycle(chain, k)))
    finally:
        if recorder is not None:
            recorder.Close()
    runner, krc = chain.runner, chain.krc
    truth, t_krc = krc.Log()
    signals, t_ctrl = runner.Log()
    runner.spool.Close()
    krc.spool.Close()
    if t_ctrl.size:  # the controller's log starts at its first tick's sample (ReadLog)
        keep = t_krc >= t_ctrl[0] - 1e-9
        truth, t_krc = {k: v[keep] for k, v in truth.items()}, t_krc[keep]
    n = min(t_krc.size, t_ctrl.size)
    if n and not np.allclose(t_krc[:n], t_ctrl[:n], atol=1e-9):
        raise RuntimeError("loopback: the KRC's and the controller's logs are not aligned")
    raw = None
    if n:
        raw = {k: v[:n] for k, v in signals.items()}
        raw.update({k: v[:n] for k, v in truth.items()})
        raw.update(StationRemoval(krc.station, krc.station_context))
    metrics, log = _RunResults(
        raw, t_krc[:n], scenario, runner.loop.path, krc.time_s, wall, failure,
        {**ChainMetrics(chain),
         "lcm_messages_logged": recorder.count if recorder is not None else 0,
         "scenario_name": scenario_name, "controller": controller}, out_dir, figures)
    if meshcat is not None and replay:
        SaveReplay(meshcat, out_dir / "replay.html" if out_dir is not None and log else None)
    spool.Remove()
    return metrics, log


def LatencyMetrics(histograms) -> dict:
    """``{key}_p50_s``, ``{key}_p99_s`` and ``{key}_max_s`` of each (key, LatencyHistogram)."""
    out = {}
    for key, histogram in histograms:
        summary = histogram.Summary()
        for q in ("p50", "p99", "max"):
            out[f"{key}_{q}_s"] = summary[f"{q}_s"]
    return out


def ChainMetrics(chain: HardwareLoopback) -> dict:
    """The hardware chain's own figures, for metrics.json.

    The bridge's replies, lost packets, holds latched, times armed (a hold
    recovered once it arms again), strangers dropped and final state; its
    reply latency (packet in to reply out, the in-process controller tick
    included), the controller's tick time and the KRC's UDP round trip
    (p50, p99, max [s]); the KRC's cycles, misses and answers later than one
    FRI cycle; messages published on the bus by channel; and every bridge
    counter under ``bridge_statistics``.
    """
    core, runner, krc = chain.core, chain.runner, chain.krc
    stats = core.stats
    out = {
        "hardware_loopback": True,
        "fri_cycle_s": chain.scenario.hardware.fri_cycle_s,
        "bridge_replies": stats.replies, "bridge_lost_packets": stats.lost,
        "bridge_holds": stats.holds, "bridge_arms": stats.arms,
        "bridge_strangers": stats.strangers, "bridge_final_state": core.state.name,
        "krc_cycles": krc.cycles, "krc_misses": krc.misses, "krc_late_answers": krc.late,
        "controller_commands": runner.commands, "controller_statuses": runner.statuses,
        "controller_foreign_commands": runner.foreign_commands,
    }
    out.update(LatencyMetrics((("bridge_reply_latency", stats.latency),
                               ("controller_tick", runner.tick),
                               ("controller_tick_cpu", runner.tick_cpu),
                               ("krc_round_trip", krc.round_trip))))
    h = chain.scenario.hardware
    out["lcm_messages_published"] = {**stats.published, h.command_channel: runner.commands}
    out["bridge_statistics"] = stats.Summary()
    return out


def _AlignedLogs(truth: dict, t_krc: np.ndarray, signals: dict, t_ctrl: np.ndarray,
                 offset_s: float = 0.0) -> tuple[dict, np.ndarray]:
    """The KRC's truth and the controller's signals on the controller's samples.

    The controller's time starts at its first status, ``offset_s`` of the KRC's
    time; its log starts at its first tick. Raises RuntimeError if the two
    logs' times do not agree.
    """
    if t_ctrl.size:
        keep = t_krc >= t_ctrl[0] + offset_s - 1e-9
        truth, t_krc = {k: v[keep] for k, v in truth.items()}, t_krc[keep]
    n = min(t_krc.size, t_ctrl.size)
    if n and not np.allclose(t_krc[:n], t_ctrl[:n] + offset_s, atol=1e-9):
        raise RuntimeError("loopback: the KRC's and the controller's logs are not aligned")
    raw = {k: v[:n] for k, v in signals.items()}
    raw.update({k: v[:n] for k, v in truth.items()})
    return raw, t_ctrl[:n]


def RunFreeRunningLoopback(
    scenario: Scenario,
    out_dir: Path | None = None,
    *,
    figures: bool = True,
    progress: bool = True,
    duration_s: float | None = None,
    controller: str = "smooth",
    link: dict | None = None,
    on_tick: Callable[[FreeRunningLoopback], None] | None = None,
    freeze_gc: bool = True,
    scenario_name: str = "run",
) -> tuple[dict, dict]:
    """Runs the scenario through the hardware chain against a free-running KRC.

    The controller here, the bridge and the simulated KRC in processes of
    their own (``FreeRunningLoopback``). Args as ``RunHardwareLoopback``, and
        link: ``LinkImpairment`` arguments for the KRC's packets.
        on_tick: Called with the chain after each round of the controller's bus.

    Outputs: as ``RunHardwareLoopback`` (no ``replay.html``: the cell is in
    another process); ``metrics.json`` adds the chain's figures
    (``FreeRunningChainMetrics``).

    Returns:
        (metrics, log).
    """
    out_dir = Path(out_dir) if out_dir is not None else None
    spool = _SpoolDir(out_dir)
    chain = FreeRunningLoopback(scenario, duration_s, controller, link=link,
                                spool_dir=spool.path, progress=progress, freeze_gc=freeze_gc,
                                finish=StationRemoval)
    scenario = chain.scenario
    recorder = StartRunRecording(chain.lcm, out_dir, scenario, scenario_name)
    try:
        failure, wall = chain.Run(on_tick)
        runner = chain.runner
        truth, t_krc, removal = chain.KrcLog()
        signals, t_ctrl = runner.Log()
    finally:
        if recorder is not None:
            recorder.Close()
        chain.Close()
    krc = chain.krc.final
    offset = (runner.start_utime or 0) / 1e6
    raw, t = _AlignedLogs(truth, t_krc, signals, t_ctrl, offset)
    if t.size:
        raw.update(removal)
    metrics, log = _RunResults(
        raw if t.size else None, t, scenario, runner.loop.path, krc["time_s"], wall, failure,
        {**FreeRunningChainMetrics(chain),
         "lcm_messages_logged": recorder.count if recorder is not None else 0,
         "scenario_name": scenario_name, "controller": controller}, out_dir, figures)
    spool.Remove()
    return metrics, log


def _RunResults(raw: dict | None, t: np.ndarray, scenario, path, sim_time_s: float,
                wall: float, failure: str | None, chain_metrics: dict, out_dir: Path | None,
                figures: bool) -> tuple[dict, dict]:
    """A hardware run's metrics and log from its aligned signals (``raw``; None when the
    controller failed before its first tick was logged), its outputs written."""
    if raw is not None:
        log = MakeLog(raw, t, scenario)
        metrics = RunMetrics(log, scenario, path, sim_time_s, wall, failure)
    else:
        log = {}
        metrics = {"sim_time_s": sim_time_s, "wall_time_s": wall, "completed": False,
                   "failure": failure or "nothing was logged"}
    metrics.update(chain_metrics)
    if out_dir is not None and not log:
        WriteMetrics(out_dir, metrics)
    elif out_dir is not None:
        WriteRunOutputs(out_dir, metrics, log, figures)
    return metrics, log


def FreeRunningChainMetrics(chain: FreeRunningLoopback) -> dict:
    """The free-running chain's figures, for metrics.json.

    Those of ``ChainMetrics`` (the KRC's and the bridge's from their
    processes' last reports), and: the bridge's stale answers and their
    share of its armed replies, the KRC's misses as a share of its cycles,
    its overruns (cycles it started late itself) and its cycles by FRI
    quality, and the priorities the children got.
    """
    runner = chain.runner
    krc, bridge = chain.krc.final, chain.bridge.final
    stats = bridge["summary"]
    cycles = max(1, krc["cycles"])
    out = {
        "hardware_loopback": True, "free_running": True,
        "fri_cycle_s": chain.scenario.hardware.fri_cycle_s,
        "bridge_replies": stats["replies"], "bridge_lost_packets": stats["lost"],
        "bridge_holds": stats["holds"], "bridge_arms": stats["arms"],
        "bridge_strangers": stats["strangers"], "bridge_final_state": bridge["state"],
        "bridge_stale_answers": stats["stale"],
        "bridge_stale_fraction": stats["stale"] / max(1, stats["replies"]),
        "bridge_unanswered_commands": stats["unanswered_commands"],
        "krc_cycles": krc["cycles"], "krc_misses": krc["misses"],
        "krc_miss_fraction": krc["misses"] / cycles, "krc_late_answers": krc["late"],
        "krc_overruns": krc["overruns"], "krc_overrun_max_s": krc["overrun_max_s"],
        "krc_quality": dict(krc["quality"]), "krc_link_dropped": krc["dropped"],
        "krc_link_delay": None if krc["delay"] is None else krc["delay"].Summary(),
        "controller_commands": runner.commands, "controller_statuses": runner.statuses,
        "controller_foreign_commands": runner.foreign_commands,
        "placement": chain.placement,
    }
    out.update(LatencyMetrics((("bridge_reply_latency", bridge["latency"]),
                               ("controller_tick", runner.tick),
                               ("controller_tick_cpu", runner.tick_cpu),
                               ("krc_round_trip", krc["round_trip"]))))
    h = chain.scenario.hardware
    out["lcm_messages_published"] = {**stats["published"], h.command_channel: runner.commands}
    out["bridge_statistics"] = stats
    out["bridge_events"] = [list(e) for e in bridge["events"]]
    return out


def HardwareSummary(latency: dict, link: str = "benchmarks/hardware_latency.md") -> str:
    """The README's paragraph on the hardware chain, from ``hardware_latency.json``'s
    target rows (500 Hz and 1 kHz, the link clean); ``link`` is the report's."""
    rows = {round(r["rate_hz"]): r for r in latency["targets"]}
    r = rows[500]
    tick = r["controller_tick_s"]
    text = (
        f"**The hardware chain against a free-running KRC** ([hardware_latency.md]({link})): "
        "the controller, the FRI bridge and the simulated KRC in three processes on one "
        f"2-core machine, `Paper` back and forth at 500 Hz, {_HowItEnded(r)}: "
        f"{r['krc_misses']} KRC misses (target 0), {100 * r['stale_fraction']:.2f} % stale "
        "answers (target at most 0.1 %), the bridge's reply p99 "
        f"{1e3 * r['bridge_reply_s'][1]:.2f} ms (target at most 0.5 ms), {r['holds']} "
        f"hold{'' if r['holds'] == 1 else 's'} (an operator re-arms the bridge after each), "
        "the grinding "
        f"{'within' if r.get('within_bounds') else 'outside'} the direct simulation's bounds; "
        f"the controller's tick took {1e3 * tick[0]:.2f} ms of the 2 ms cycle at p50 and "
        f"{1e3 * tick[1]:.2f} ms at p99, and the simulated KRC started "
        f"{100 * r['krc_overruns'] / max(1, r['cycles']):.0f} % of its cycles late itself.")
    k = rows.get(1000)
    if k is not None:
        text += (f" At 1 kHz, {_HowItEnded(k)}: {100 * k['krc_miss_fraction']:.2f} % KRC "
                 f"misses (target at most 0.1 %), {100 * k['stale_fraction']:.1f} % stale "
                 "answers.")
    return text


def _HowItEnded(row: dict) -> str:
    """"over 10.0 simulated minutes", or "ended after 1.0 of them (why)"."""
    minutes = row["sim_time_s"] / 60.0
    if row["completed"]:
        return f"over {minutes:.1f} simulated minutes"
    why = (row["failure"].split(":")[0] if row["failure"]
           else f"the supervisor's safety stop, {', '.join(dict.fromkeys(row['safety_trips']))}")
    return f"ended after {minutes:.1f} simulated minutes ({why})"
