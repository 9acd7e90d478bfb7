"""The hardware chain against a KRC that does not wait: ``FreeRunningLoopback``.

Three processes, as on the real cell:

    controller (this process)  <-- UdpLcm on 127.0.0.1 -->  bridge (its own process)
        <-- FRI 1.x UDP on 127.0.0.1 -->  simulated KRC (its own process)

- The simulated KRC runs free (``SimulatedKrc.RunFree``): one cycle every
  ``hardware.fri_cycle_s`` of wall time, an answer that is late or missing a
  miss, its FRI quality from the miss statistics.
- The bridge (``grinding.hardware.fri_bridge``, on the wall clock) answers
  each measurement by its deadline from the freshest command it has: the
  controller's answer to the previous status, if it came in time. SIGUSR1
  re-arms it, as it does the ``grinding-fri-bridge`` process.
- The controller (``LcmControllerLoop``) runs here, clocked by the statuses,
  beside the bridge (a command that comes too late makes a stale answer).

The LCM bus between the controller and the bridge is ``UdpLcm`` (LCM's UDP
datagrams, unicast on 127.0.0.1: no multicast in tests); the real cell uses
LCM's multicast with TTL 0 in the same place. Each child reports to this
process through a pipe: the bridge each of its events (armed, hold,
re-armed) and, every ``report_every_s``, its statistics; the KRC, every
``report_every_s``, its counters and round-trip histogram, and at the end
its log (the simulated cell's ground truth, in a file). Nothing here
waits for another process in its cycle.

Where each process runs (``CpuPlan``), as on the cell's real-time computer:
on a machine of two CPUs or more the controller gets a CPU of its own (the
last one), at SCHED_FIFO below the bridge's priority, for the length of
``Run``; the bridge (SCHED_FIFO) and the KRC share the others, the bridge
preempting the KRC's physics when a packet comes. What each got is in
``placement``. Without pinning (``pin_cpus=False``, or one CPU) the kernel
places them, and the controller's tick shares its core with the KRC's
physics. The lockstep chain in one process
(``grinding.diagrams.hardware_loopback``) stays for deterministic tests.
"""

from __future__ import annotations

import copy
import gc
import math
import multiprocessing
import os
import signal
import tempfile
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path

import numpy as np

from grinding.config import LoadScenario, Scenario, ValidateScenario, WriteScenario
from grinding.diagrams.hardware_loopback import KRC_LOGGED
from grinding.diagrams.lcm_loop import LcmControllerLoop
from grinding.hardware.latency import FrozenGc, LatencyHistogram
from grinding.hardware.lcm_udp import UdpLcm

_SPAWN = multiprocessing.get_context("spawn")
_NAME = "free_running"  # the scenario's name in the file the children read


def RssMb() -> float:
    """The process's resident memory [MB] (Linux /proc)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return math.nan


BRIDGE_FIFO_PRIORITY = 10  # the bridge answers the KRC: it preempts everything else
CONTROLLER_FIFO_PRIORITY = 5


def RaisePriority(realtime: bool, fifo_priority: int = BRIDGE_FIFO_PRIORITY) -> str:
    """Raises this process's scheduling priority, as a real-time part of the chain
    gets on the cell's computer: SCHED_FIFO at ``fifo_priority`` (``realtime``, for a
    process that only ever blocks between its cycles) or nice -10. Returns what it
    got ("fifo", "nice -10" or "none": not permitted)."""
    if realtime:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(fifo_priority))
            return "fifo"
        except (OSError, AttributeError):
            pass
    try:
        os.setpriority(os.PRIO_PROCESS, 0, -10)
        return "nice -10"
    except OSError:
        return "none"


def CpuPlan(cpus) -> tuple[set[int], set[int]] | None:
    """(the controller's CPUs, the bridge's and the KRC's) from the CPUs this process
    may use: the last one alone for the controller, the others for the two children;
    None with fewer than two (nothing to pin)."""
    cpus = sorted(set(cpus))
    if len(cpus) < 2:
        return None
    return {cpus[-1]}, set(cpus[:-1])


def PinTo(cpus: set[int] | None) -> str:
    """Pins this process to ``cpus`` (None: leaves it); returns them as text
    ("0,1"), or "any" (not pinned, or not permitted)."""
    if not cpus:
        return "any"
    try:
        os.sched_setaffinity(0, cpus)
    except (OSError, AttributeError):
        return "any"
    return ",".join(str(c) for c in sorted(cpus))


class ControllerPlacement:
    """For the length of a ``with``: this process (the controller) on ``cpus`` at
    SCHED_FIFO ``CONTROLLER_FIFO_PRIORITY`` (or nice -10); then back as it was.

    Attributes:
        priority, cpus: What it got ("fifo", "nice -10", "none"; the CPUs as text).
    """

    def __init__(self, cpus: set[int] | None):
        self._cpus = cpus
        self.priority, self.cpus = "none", "any"

    def __enter__(self) -> ControllerPlacement:
        self._affinity = _Try(os.sched_getaffinity, 0)
        self._policy = _Try(os.sched_getscheduler, 0)
        self._param = _Try(os.sched_getparam, 0)
        self._nice = _Try(os.getpriority, os.PRIO_PROCESS, 0)
        self.cpus = PinTo(self._cpus)
        self.priority = RaisePriority(True, CONTROLLER_FIFO_PRIORITY)
        return self

    def __exit__(self, *exc) -> bool:
        if self._policy is not None and self._param is not None:
            _Try(os.sched_setscheduler, 0, self._policy, self._param)
        if self._nice is not None:
            _Try(os.setpriority, os.PRIO_PROCESS, 0, self._nice)
        if self._affinity is not None:
            _Try(os.sched_setaffinity, 0, self._affinity)
        return False


def DescribePlacement(placement: dict) -> str:
    """``FreeRunningLoopback.placement`` as a sentence for a report."""
    def one(name: str, label: str) -> str:
        p = placement.get(name) or {"priority": "none", "cpus": "any"}
        where = "any CPU" if p["cpus"] == "any" else f"CPU {p['cpus']}"
        priority = "normal priority" if p["priority"] == "none" else p["priority"]
        return f"{label} {priority} on {where}"
    return "placement: " + ", ".join((one("controller", "the controller"),
                                      one("bridge", "the bridge"), one("krc", "the KRC")))


def _Try(function, *args):
    """``function(*args)``, or None if the system refuses (or lacks) it."""
    try:
        return function(*args)
    except (OSError, AttributeError):
        return None


def _Send(conn, message) -> None:
    try:
        conn.send(message)
    except (BrokenPipeError, OSError):
        pass  # the parent is gone: nothing to tell


def _BridgeMain(scenario: str, controller_lcm: tuple[str, int], conn, stop,
                report_every_s: float, freeze_gc: bool, cpus: set[int] | None) -> None:
    """The bridge's process: a core on the wall clock, its UDP server and its bus
    (``scenario``: the scenario file's path; ``cpus``: where it runs, None anywhere)."""
    from grinding.hardware.fri_bridge import BridgeConfig, FriBridgeCore, FriBridgeUdp
    from grinding.hardware.simulated_krc import PreciseSleeps

    scenario = LoadScenario(scenario, name=_NAME)
    PreciseSleeps()
    pinned = PinTo(cpus)
    priority = RaisePriority(realtime=True)
    config = BridgeConfig.FromScenario(scenario)
    lcm = UdpLcm("127.0.0.1", 0, peers=(controller_lcm,))
    core = FriBridgeCore(config, lcm, clock=time.monotonic)
    udp = FriBridgeUdp(core, "127.0.0.1", 0, silence_timeout_s=0.2)
    signal.signal(signal.SIGUSR1, lambda *_: core.Rearm())
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    _Send(conn, ("ready", {"fri": udp.address, "lcm": lcm.address, "pid": os.getpid(),
                           "priority": priority, "cpus": pinned}))
    done = threading.Event()
    state = {"events": 0, "report": time.monotonic() + report_every_s}

    def after_packet() -> None:
        while state["events"] < core.event_count:
            utime, text = core.events[state["events"] - core.event_count]
            state["events"] += 1
            _Send(conn, ("event", {"t": time.monotonic(), "utime": utime, "text": text,
                                   "state": core.state.name}))
        now = time.monotonic()
        if now >= state["report"]:
            state["report"] = now + report_every_s
            _Send(conn, ("stats", _BridgeReport(core, now)))
        if stop.is_set():
            done.set()

    def watch() -> None:
        stop.wait()
        done.set()

    threading.Thread(target=watch, daemon=True).start()
    try:
        with FrozenGc() if freeze_gc else _Nothing():
            udp.Serve(done, after_packet=after_packet)
    finally:
        udp.Close()
        _Send(conn, ("final", _BridgeReport(core, time.monotonic())))
        lcm.Close()
        conn.close()


def _BridgeReport(core, now: float) -> dict:
    return {"t": now, "state": core.state.name, "summary": core.stats.Summary(),
            "latency": core.stats.latency.Copy(), "events": list(core.events),
            "hold_reason": core.hold_reason, "rss_mb": RssMb(), "cpu_s": time.process_time()}


class _Nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def _KrcMain(scenario: str, bridge: tuple[str, int], conn, go, stop, end_s: float,
             out_dir: str, link: dict | None, report_every_s: float, freeze_gc: bool,
             finish: Callable | None, cpus: set[int] | None) -> None:
    """The simulated KRC's process: its cell, free-running, then its log in ``out_dir``
    (``scenario``: the scenario file's path; ``cpus``: where it runs, None anywhere)."""
    from grinding.diagrams.station import InitializeContext, MakeGrindingStation
    from grinding.hardware.simulated_krc import LinkImpairment, SimulatedKrc

    scenario = LoadScenario(scenario, name=_NAME)
    krc = SimulatedKrc(scenario, bridge, MakeGrindingStation(scenario),
                       lambda station, context: InitializeContext(station, context, scenario),
                       logged=KRC_LOGGED, host=scenario.hardware.krc_address, spool_dir=out_dir)
    impairment = LinkImpairment(**link) if link else None
    pinned = PinTo(cpus)
    _Send(conn, ("ready", {"pid": os.getpid(), "priority": RaisePriority(realtime=False),
                           "cpus": pinned}))
    go.wait()
    every = max(1, round(report_every_s / scenario.hardware.fri_cycle_s))

    def on_cycle(k: int) -> None:
        if (k + 1) % every == 0:
            _Send(conn, ("stats", _KrcReport(krc, impairment)))

    failure = None
    try:
        with FrozenGc() if freeze_gc else _Nothing():
            krc.RunFree(end_s, stop=stop, on_cycle=on_cycle, link=impairment)
    except RuntimeError as e:  # a diverging simulation: keep what was logged
        failure = str(e).splitlines()[0]
    finally:
        krc.Close()
    data, times = krc.Log()
    arrays = {f"signal:{k}": np.asarray(v) for k, v in data.items()}
    extra = {} if finish is None else finish(krc.station, krc.station_context)
    arrays.update({f"extra:{k}": np.asarray(v) for k, v in extra.items()})
    path = Path(out_dir) / "krc_log.npz"
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, t=times, **arrays)
    os.replace(tmp, path)
    if krc.spool is not None:
        krc.spool.Close()
    report = _KrcReport(krc, impairment)
    report.update(failure=failure or krc.failure, log=str(path))
    _Send(conn, ("final", report))
    conn.close()


def _KrcReport(krc, impairment) -> dict:
    return {"t": time.monotonic(), "time_s": krc.time_s, "cycles": krc.cycles,
            "misses": krc.misses, "late": krc.late, "overruns": krc.overruns,
            "overrun_max_s": krc.overrun_max_s, "quality": dict(krc.quality_counts),
            "last_quality": int(krc.quality), "state": int(krc.state),
            "round_trip": krc.round_trip.Copy(), "rss_mb": RssMb(),
            "cpu_s": time.process_time(),
            "dropped": 0 if impairment is None else impairment.dropped,
            "delay": None if impairment is None else impairment.delay.Copy()}


KEPT_REPORTS = 60  # each child's latest statistics reports kept (a minute at one a second)


class _Child:
    """A child process and its pipe: its reports as they come.

    Of the statistics reports (``stats``), the latest ``KEPT_REPORTS`` are kept: each
    holds a latency histogram (about 17 KB), and a half-hour soak kept every one (the
    controller's process grew by 2-3 MB a minute). Every event is kept.
    """

    def __init__(self, target, name: str, **kwargs):
        self.conn, child_conn = _SPAWN.Pipe(duplex=False)
        self.process = _SPAWN.Process(target=target, kwargs={**kwargs, "conn": child_conn},
                                      name=name, daemon=True)
        self.process.start()
        child_conn.close()
        self.name = name
        self.ready: dict | None = None
        self.stats: deque[dict] = deque(maxlen=KEPT_REPORTS)
        self.events: list[dict] = []
        self.final: dict | None = None

    def Drain(self, timeout_s: float = 0.0) -> None:
        """Takes every report that has come (waits up to ``timeout_s`` for the first)."""
        try:
            if not self.conn.poll(timeout_s):
                return
            while self.conn.poll():
                kind, body = self.conn.recv()
                if kind == "ready":
                    self.ready = body
                elif kind == "stats":
                    self.stats.append(body)
                elif kind == "event":
                    self.events.append(body)
                else:
                    self.final = body
        except (EOFError, OSError):
            pass

    def Await(self, attribute: str, timeout_s: float):
        """Waits for the report ``attribute`` ("ready", "final")."""
        deadline = time.monotonic() + timeout_s
        while getattr(self, attribute) is None:
            if not self.process.is_alive():
                self.Drain(0.0)
                if getattr(self, attribute) is None:
                    raise RuntimeError(f"the {self.name} process ended (exit code "
                                       f"{self.process.exitcode})")
            if time.monotonic() > deadline:
                raise RuntimeError(f"the {self.name} process: no answer in {timeout_s:g} s")
            self.Drain(0.05)
        return getattr(self, attribute)

    def Stop(self, timeout_s: float) -> None:
        """Waits for the process to end (then ends it)."""
        self.process.join(timeout_s)
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(2.0)
        self.Drain(0.0)
        self.conn.close()


class FreeRunningLoopback:
    """The controller here, the bridge and a free-running simulated KRC in processes of
    their own (module docstring).

    Args:
        scenario: A validated scenario; it is run with ``hardware.interface:
            lcm`` on 127.0.0.1 (a copy is changed, validated again).
        duration_s: Controller time to command for (default the path plus
            ``settle_time_s``).
        controller: The controller diagram's name.
        link: ``LinkImpairment`` arguments for the KRC's packets (None: clean).
        spool_dir: Where the children leave their files and the logs are
            spooled (default a temporary folder, removed by :meth:`Close`).
        progress: Print the controller's progress on stderr.
        freeze_gc: Freeze the garbage collector around each process's loop.
        report_every_s: How often the children report their statistics [s].
        finish: A module-level function the KRC's process calls with (station,
            station context) at the end; its arrays come back in ``krc_extra``.
        status_timeout_s: The run ends if no status comes for this long [s].
        pin_cpus: Give the controller a CPU of its own, the children the others
            (``CpuPlan``; module docstring). False: the kernel places them.

    Attributes:
        scenario, lcm, runner: The scenario as run, the controller's bus and loop.
        bridge, krc: The children (their reports: ``stats``, ``events``, ``final``).
        bridge_pid: The bridge's process id (SIGUSR1 re-arms it).
        placement: Each process's priority and CPUs ({"controller": {"priority":
            ..., "cpus": ...}, "bridge": ..., "krc": ...}; the controller's once
            ``Run`` has begun).

    Raises:
        ScenarioError: If the scenario's timing does not suit the LCM interface.
        RuntimeError: If a child does not start.
    """

    def __init__(self, scenario: Scenario, duration_s: float | None = None,
                 controller: str = "smooth", link: dict | None = None,
                 spool_dir: str | os.PathLike | None = None, progress: bool = False,
                 freeze_gc: bool = True, report_every_s: float = 1.0,
                 finish: Callable | None = None, status_timeout_s: float = 5.0,
                 pin_cpus: bool = True):
        scenario = copy.deepcopy(scenario)
        h = scenario.hardware
        h.interface = "lcm"
        h.bridge_host = h.krc_address = "127.0.0.1"
        ValidateScenario(scenario)
        self.scenario = scenario
        self._temp = (tempfile.TemporaryDirectory(prefix="grinding-free-running-")
                      if spool_dir is None else None)
        self.spool_dir = Path(self._temp.name if spool_dir is None else spool_dir)
        self.spool_dir.mkdir(parents=True, exist_ok=True)
        self._freeze_gc = freeze_gc
        self._status_timeout = status_timeout_s
        plan = CpuPlan(os.sched_getaffinity(0)) if pin_cpus else None
        self._controller_cpus, children_cpus = plan if plan is not None else (None, None)
        self.placement = {"controller": {"priority": "none", "cpus": "any"}}
        scenario_file = str(self.spool_dir / "free_running_scenario.yaml")
        WriteScenario(scenario_file, scenario, _NAME)
        self.lcm = UdpLcm("127.0.0.1", 0)
        self._bridge_stop, self._krc_stop, self._go = _SPAWN.Event(), _SPAWN.Event(), \
            _SPAWN.Event()
        self.bridge = _Child(_BridgeMain, "fri-bridge", scenario=scenario_file,
                             controller_lcm=self.lcm.address, stop=self._bridge_stop,
                             report_every_s=report_every_s, freeze_gc=freeze_gc,
                             cpus=children_cpus)
        self.krc = None
        try:
            ready = self.bridge.Await("ready", 120.0)
            self.bridge_pid = ready["pid"]
            self.lcm.AddPeer(ready["lcm"])
            self.runner = LcmControllerLoop(scenario, self.lcm, duration_s, controller,
                                            spool_dir=self.spool_dir, progress=progress)
            self.krc = _Child(_KrcMain, "simulated-krc", scenario=scenario_file,
                              bridge=ready["fri"], go=self._go, stop=self._krc_stop,
                              end_s=self.runner.end_s + 10 * h.fri_cycle_s,
                              out_dir=str(self.spool_dir), link=link,
                              report_every_s=report_every_s, freeze_gc=freeze_gc,
                              finish=finish, cpus=children_cpus)
            self.krc.Await("ready", 120.0)
            for name, child in (("bridge", self.bridge), ("krc", self.krc)):
                self.placement[name] = {"priority": child.ready["priority"],
                                        "cpus": child.ready["cpus"]}
        except BaseException:
            self.Close()
            raise
        self.failure: str | None = None

    def Run(self, on_tick: Callable[[FreeRunningLoopback], None] | None = None
            ) -> tuple[str | None, float]:
        """Runs the chain to the controller's end; returns (failure, wall time [s]).

        ``on_tick`` is called here after each round of the controller's bus
        (a few milliseconds apart; e.g. an operator re-arming the bridge).
        The KRC stops when the controller does, or on its own end. The
        failure is the first of: the KRC's simulation failing or leaving
        command mode, the controller's, a silence of the statuses, the
        bridge's hold reason (None if none).
        """
        runner, lcm = self.runner, self.lcm
        silence = None
        with (ControllerPlacement(self._controller_cpus) as placed,
              FrozenGc() if self._freeze_gc else _Nothing()):  # (its collection before the go)
            self.placement["controller"] = {"priority": placed.priority, "cpus": placed.cpus}
            wall_start = time.perf_counter()
            self._go.set()
            last = time.monotonic() + 1.0  # the KRC's first cycle comes after its start
            while not runner.done:
                if lcm.HandleSubscriptions(5):
                    last = time.monotonic()
                elif time.monotonic() - last > self._status_timeout:
                    silence = f"no status message for {self._status_timeout:g} s"
                    break
                self.krc.Drain()
                self.bridge.Drain()
                if self.krc.final is not None:
                    break
                if on_tick is not None:
                    on_tick(self)
        wall = time.perf_counter() - wall_start
        self._krc_stop.set()
        self.krc.Await("final", 60.0)
        self._bridge_stop.set()
        self.bridge.Await("final", 30.0)
        self.krc.Stop(10.0)
        self.bridge.Stop(10.0)
        while lcm.HandleSubscriptions(0):  # what the bridge sent last (for the record)
            pass
        gc.collect()
        krc, bridge = self.krc.final, self.bridge.final
        return (krc["failure"] or runner.failure or silence or bridge["hold_reason"]), wall

    def KrcLog(self) -> tuple[dict[str, np.ndarray], np.ndarray, dict[str, np.ndarray]]:
        """The KRC's logged station outputs by port name, their sample times, and
        the arrays of ``finish``."""
        with np.load(self.krc.final["log"]) as f:
            signals = {k.split(":", 1)[1]: f[k] for k in f.files if k.startswith("signal:")}
            extra = {k.split(":", 1)[1]: f[k] for k in f.files if k.startswith("extra:")}
            return signals, f["t"], extra

    def Rearm(self) -> None:
        """Re-arms the bridge (SIGUSR1, as an operator does)."""
        os.kill(self.bridge_pid, signal.SIGUSR1)

    def Close(self) -> None:
        """Ends the children (if still running) and closes the bus and the spool folder."""
        for event in (self._krc_stop, self._bridge_stop, self._go):
            event.set()
        for child in (self.krc, self.bridge):
            if child is not None and child.process.is_alive():
                child.Stop(10.0)
        self.lcm.Close()
        if getattr(self, "runner", None) is not None and self.runner.spool is not None:
            self.runner.spool.Close()
        if self._temp is not None:
            self._temp.cleanup()


class RearmingOperator:
    """An operator who re-arms the bridge ``rearm_after_s`` after each hold (SIGUSR1),
    from the bridge's events as they come: ``FreeRunningLoopback.Run``'s ``on_tick``.

    Args:
        rearm_after_s: Wall time from a hold to the re-arm [s].
        on_start: Called once, at the first call (the run's start), e.g. to reset
            a measurement that must not count the set-up.
        clock: The wall clock the bridge stamps its events with [s] (monotonic).

    Attributes:
        rearms: Re-arms sent.
    """

    def __init__(self, rearm_after_s: float, on_start: Callable[[], object] | None = None,
                 clock: Callable[[], float] = time.monotonic):
        self.rearm_after_s = rearm_after_s
        self.rearms = 0
        self._seen = 0
        self._held_at: float | None = None
        self._on_start = on_start
        self._clock = clock

    def __call__(self, chain) -> None:
        if self._on_start is not None:
            self._on_start()
            self._on_start = None
        events = chain.bridge.events
        while self._seen < len(events):
            event = events[self._seen]
            self._seen += 1
            self._held_at = event["t"] if event["state"] == "HOLD" else None
        if self._held_at is not None and self._clock() - self._held_at >= self.rearm_after_s:
            chain.Rearm()
            self.rearms += 1
            self._held_at = None


def MergeHistograms(a: LatencyHistogram | None, b: LatencyHistogram) -> LatencyHistogram:
    """``b`` (a later copy of the same histogram) when ``a`` is None, else ``b.Since(a)``."""
    return b if a is None else b.Since(a)
