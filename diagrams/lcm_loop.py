"""The controller on the LCM station, clocked by the arm's status messages.

On hardware the controller's time is the robot's: ``LcmControllerLoop``
advances the controller diagram to each ``lcmt_iiwa_status``'s time (its
``utime`` less the first one's) and, on a control tick, publishes the
command computed from that very status (``AdvancePendingEvents`` runs the
tick's updates, then the station's forced-publish command publisher). One
status in, one command out, in the order the bus delivers them: the same
sequence of messages gives the same commands, which is what makes a lockstep
loopback deterministic and a log replayable (``ReplayLog``).

The status handler runs inside whatever calls ``HandleSubscriptions`` on the
bus: ``RunOnLcm``'s own loop for a controller process, or the bridge's wait
for the command when both share one process (memq).
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
from drake import lcmt_iiwa_command, lcmt_iiwa_status
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from diagrams.baselines import MakeNamedController
from diagrams.controller import MakePath, SeedController
from diagrams.grinding_run import (
    COMMANDS,
    LOGGED,
    MEASUREMENTS,
    AddSignalLogger,
    ClosedLoop,
    MakeLog,
    RunMetrics,
    WriteRunOutputs,
)
from diagrams.lcm_station import MakeLcmStation
from grinding.cell_model import WallFacePose
from grinding.metrics import WriteStrictJson
from grinding.scenario import Scenario

# What the LCM side can log: the controller's signals and the measured ones.
LCM_LOGGED = tuple(entry for entry in LOGGED if not entry[1].startswith("true_"))


def BuildLcmClosedLoop(scenario: Scenario, lcm, controller: str = "smooth") -> ClosedLoop:
    """The LCM station and the controller, connected port by port, plus a logger.

    ``controller`` names the controller diagram, as in
    ``diagrams.grinding_run.BuildClosedLoop``.
    """
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeLcmStation(scenario, lcm))
    path = MakePath(scenario)
    controller = builder.AddNamedSystem(
        "controller", MakeNamedController(controller, scenario, path))
    for name in COMMANDS:
        builder.Connect(controller.GetOutputPort(name), station.GetInputPort(name))
    for name in MEASUREMENTS:
        builder.Connect(station.GetOutputPort(name), controller.GetInputPort(name))
    logger = AddSignalLogger(builder, {"station": station, "controller": controller},
                             LCM_LOGGED, scenario.control.rate_hz)
    diagram = builder.Build()
    diagram.set_name("grinding_lcm_closed_loop")
    return ClosedLoop(diagram, station, controller, logger, path)


class LcmControllerLoop:
    """Runs the controller diagram one status message at a time.

    Subscribes to ``hardware.status_channel`` after the station's own
    subscribers (so a status is latched before its tick runs).

    Args:
        scenario: A validated scenario.
        lcm: The bus (DrakeLcmInterface).
        duration_s: Controller time after which it stops commanding (the
            bridge then holds); default the path plus ``settle_time_s``.
        controller: The controller diagram's name (default the paper's).

    Attributes:
        tick_s: Wall time of each status's processing [s].
        failure: Why the controller stopped early (None while it runs).
        done: Whether it has stopped (end reached or failed).
    """

    def __init__(self, scenario: Scenario, lcm, duration_s: float | None = None,
                 controller: str = "smooth"):
        self.scenario = scenario
        self.loop = BuildLcmClosedLoop(scenario, lcm, controller)
        self.simulator = Simulator(self.loop.diagram)
        context = self.simulator.get_mutable_context()
        SeedController(self.loop.controller, context, scenario)
        self._publisher = self.loop.station.GetSubsystemByName("command_publisher")
        self._publisher_context = self._publisher.GetMyContextFromRoot(context)
        self.end_s = (self.loop.path.duration + scenario.settle_time_s
                      if duration_s is None else duration_s)
        self._period = 1.0 / scenario.control.rate_hz
        self._utime0: int | None = None
        self.tick_s: list[float] = []
        self.statuses = 0
        self.commands = 0
        self.failure: str | None = None
        self.done = False
        lcm.Subscribe(scenario.hardware.status_channel, self._OnStatus)

    @property
    def time_s(self) -> float:
        """The controller's time [s]."""
        return self.simulator.get_context().get_time()

    def _OnStatus(self, data: bytes) -> None:
        if self.done:
            return
        try:
            self._Tick(lcmt_iiwa_status.decode(data).utime)
        except Exception as e:  # noqa: BLE001 (an LCM handler must not throw)
            self.failure = f"{type(e).__name__}: {str(e).splitlines()[0]}"
            self.done = True

    def _Tick(self, utime: int) -> None:
        start = time.perf_counter()
        if self._utime0 is None:
            self._utime0 = utime
            self.simulator.Initialize()
            t = 0.0
        else:
            t = (utime - self._utime0) / 1e6
            if t <= self.time_s:
                return  # a repeated or older status
            self.simulator.AdvanceTo(t)
        self.simulator.AdvancePendingEvents()
        ticks = t / self._period
        if abs(ticks - round(ticks)) < 1e-6:
            self._publisher.ForcedPublish(self._publisher_context)
            self.commands += 1
        self.tick_s.append(time.perf_counter() - start)
        self.statuses += 1
        if t >= self.end_s - 1e-9:
            self.done = True

    def Log(self) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """The logged signals by port name, and their sample times."""
        data = self.loop.logger.FindLog(self.simulator.get_context())
        out, row = {}, 0
        for _, port, size in LCM_LOGGED:
            values = data.data()[row:row + size]
            out[port] = values.T if size > 1 else values[0]
            row += size
        return out, data.sample_times()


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
        progress: Print the controller's time on stderr.
        controller: The controller diagram's name.

    Returns:
        (metrics, log).
    """
    from pydrake.lcm import DrakeLcm

    from grinding.lcm_log import StartRunRecording
    from grinding.scenario import ScenarioError

    url = scenario.hardware.lcm_url
    if lcm is None and url.startswith("memq"):
        raise ScenarioError(
            f"scenario field 'hardware.lcm_url': {url} stays inside this process, where no "
            "bridge runs; use a URL the bridge uses too (e.g. udpm://...)")
    lcm = lcm if lcm is not None else DrakeLcm(url)
    out_dir = Path(out_dir) if out_dir is not None else None
    recorder = StartRunRecording(lcm, out_dir, scenario)
    runner = LcmControllerLoop(scenario, lcm, controller=controller)
    failure = None
    start = last = shown = time.monotonic()
    try:
        while not runner.done:
            if lcm.HandleSubscriptions(10):
                last = time.monotonic()
            elif time.monotonic() - last > status_timeout_s:
                failure = (f"no status message on {scenario.hardware.status_channel} for "
                           f"{status_timeout_s:g} s")
                break
            if progress and time.monotonic() - shown > 0.5:
                shown = time.monotonic()
                print(f"\rcontroller time {runner.time_s:7.2f} / {runner.end_s:.2f} s",
                      end="", file=sys.stderr, flush=True)
    finally:
        if recorder is not None:
            recorder.Close()
    if progress:
        print(file=sys.stderr)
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
    from pydrake.lcm import DrakeLcm

    from grinding.lcm_log import ReadLcmLog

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
