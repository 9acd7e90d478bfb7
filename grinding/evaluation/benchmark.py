"""``grinding-bench``: the smooth transition against the baselines, and what the loop costs.

Writes ``results.md``, ``results.json`` and ``impact_vs_speed.png`` into
``--out`` (default: a new folder under ``runs/``; the committed results are
regenerated with ``grinding-bench --out benchmarks``) and prints the figures.
The results are plain JSON-able dicts, the cost targets typed (:class:`Target`,
each bound written once); ``results.md`` is rendered from them by
:mod:`grinding.evaluation.benchmark_report`.
Nothing here is a timed assertion; the tests only check that it runs and
that its table is well formed.

1. Contact quality. Each controller (``grinding.control.baselines.CONTROLLER_NAMES``)
   runs the ``Short`` scenario (one 3 cm stroke) from the paper's initial pose
   at each approach speed ``task.approach_speed_m_per_s``. So that the path
   still moves at that speed when the disc reaches the wall, its approach
   ends ``max(task.approach_overtravel_m, braking distance + 2 mm, the
   impedance's setpoint depth + 1 mm)`` behind the face (the same path for every controller),
   and the dwell on the wall is 2.5 s (to see the force settle before the
   stroke). Per run: the metrics of ``metrics.json`` (``impact_overshoot_N``,
   ``contact_force_max_N``, ``force_error_rms_N``, ``path_error_max_mm``,
   ``free_space_error_max_mm``), the disc's normal speed just before first
   contact, the largest one-tick step of S_f, and the settling time: from first
   contact until the true contact force stays within 2 N of F_final, up to the
   start of the stroke (null if it never does), and the first trip the safety
   supervisor recorded (it only records in the sweep: ``safety.enabled: false``).
2. Cost, on the default scenario (``Paper``) with the geometric distance:
   - the realtime factor of the whole run, and of its free-space and contact
     phases, timed per 0.25 s of simulated time by a Simulator monitor (the
     closed loop exactly as ``grinding-sim`` builds and runs it: one
     AdvanceTo, logger included);
   - the physics alone: the same station (plant, emulated KUKA driver, F/T
     sensor, process force), its four command inputs fed by constant sources
     (ConstantVectorSource): the arm held at its initial pose (free space) or
     pressing the disc on the wall with a constant joint torque J^T F_final
     (contact), positioning joints at 1000 N.m/rad. Its realtime factor
     weighted by the full run's phase durations gives the ratio full loop /
     physics alone (the controller's overhead), also per phase. These runs,
     and the camera's 30 Hz run, are each repeated ``COST_REPEATS`` times and
     the fastest is kept (:func:`_Fastest`);
   - the controller's tick time inside the running loop: while the closed
     loop runs, every Python callback of the controller's LeafSystems (output
     calculations, cache entries, discrete updates: each block declares them
     through the project's hook, ``grinding.framework.callback_times.Timed``, which
     times them with ``time.perf_counter`` when the diagram is built inside a
     ``CallbackTimes`` recording, exclusive of nested callbacks of other
     blocks) is summed per 2 ms control period, between the contact solver's
     steps; p50 and p99 over all periods and over the periods in contact. The
     same for the station's Python blocks. The controller alone (inputs
     fixed, changed at the plant's step and the F/T at its rate, no plant
     between ticks) gives the isolated figures; ``ColdCacheCost`` times the
     arm kinematics alone with hot caches and after a sweep of memory;
   - the hardware path at a 1 ms FRI cycle: the lockstep loopback's
     controller tick (p50, p99, max), Python's GC frozen after the setup;
   - how the realtime factor scales with the path length (the Short stroke,
     the first two waypoints, the whole path) and with the camera: D_wall
     from the camera (``--distance camera``, ``camera.rate_hz`` 10, 30, 60 Hz:
     the station renders each frame the controller samples, the controller
     detects the marker), and the tick time with the camera distance;
   - each block's own callback time per control period (the same wrapping,
     keyed by block), and pydrake's floor per Python callback
     (:func:`CallbackFloor`).
3. Where the time goes: a cProfile summary of the default run's first 12 s
   (approach, contact, force ramp), top functions by self time and by
   cumulative time, and the self time per module.

``--quick`` runs everything on tiny durations (one speed, a start 15 mm from
the wall, a 5 mm stroke, a 0.2 s force ramp): for the test, not for the figures.
"""

from __future__ import annotations

import cProfile
import json
import math
import os
import pstats
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from grinding.config import LoadScenario, ModelsDir, Scenario
from grinding.config.outputs import AtomicPath, WriteText
from grinding.control.baselines import CONTROLLER_NAMES
from grinding.control.opspace import POSITIONING_JOINTS, ArmKinematicsCalculator
from grinding.control.wrist_impedance import JointImpedanceCommands
from grinding.diagrams.closed_loop import BuildClosedLoop
from grinding.diagrams.controller import MakeController
from grinding.diagrams.station import InitializeContext, MakeGrindingStation
from grinding.evaluation.benchmark_report import Markdown
from grinding.evaluation.contact_quality import (
    CONTACT_N,
    SPEEDS_MM_S,
    VARIANTS,
    ImpactPlot,
    RunContactQuality,
)
from grinding.evaluation.hardware_runs import RunHardwareLoopback
from grinding.evaluation.metrics import WriteStrictJson
from grinding.framework.callback_times import CallbackTimes
from grinding.model.arm_model import ArmModel
from grinding.model.cell_model import MakeArmModel, WallFacePose
from grinding.model.kinematics import SolveToolOnWall, StartPose

# The realtime-factor runs of the targets are repeated and the fastest kept (_Fastest).
COST_REPEATS = 2


# ---------------------------------------------------------------------------
# Cost: realtime factors.


def _ContactForce(station, root_context, n_W) -> float:
    context = station.GetMyContextFromRoot(root_context)
    return float(station.GetOutputPort("true_contact_force_W").Eval(context) @ n_W)


def _PhaseTiming(chunks: list[tuple[float, float, bool, float]]) -> dict:
    """Realtime factors of the whole run and of its free-space / contact chunks.

    Each chunk is (simulated s, wall s, in contact, process CPU s). The CPU
    share (CPU / wall) below 1 says the machine was shared meanwhile; the
    CPU-time realtime factor is less sensitive to that.
    """
    out = {}
    for key, pick in (("", lambda c: True), ("_free", lambda c: not c[2]),
                      ("_contact", lambda c: c[2])):
        sim = sum(c[0] for c in chunks if pick(c))
        wall = sum(c[1] for c in chunks if pick(c))
        cpu = sum(c[3] for c in chunks if pick(c))
        out["sim_time_s" + key] = sim
        out["wall_time_s" + key] = wall
        out["realtime_factor" + key] = sim / wall if wall > 0 else math.nan
        out["realtime_factor_cpu" + key] = sim / cpu if cpu > 0 else math.nan
    out["cpu_share"] = (sum(c[3] for c in chunks) / out["wall_time_s"]
                        if out["wall_time_s"] > 0 else math.nan)
    return out


# A monitor's usual answer, made once (the monitors run at every step of the timed runs).
_NOTHING = EventStatus.DidNothing()


class _ChunkTimer:
    """A Simulator monitor that times the run per ``chunk_s`` of simulated time.

    Each chunk is (simulated s, wall s, in contact at its end, process CPU
    s); ``first_contact`` is the end of the first chunk in contact. With
    ``sampler`` (a ``TickSampler``) it also closes its per-period samples.
    """

    def __init__(self, station, root_context, n_W, chunk_s: float, sampler=None):
        self._station, self._root, self._n_W = station, root_context, n_W
        self._chunk = chunk_s
        self._sampler = sampler
        self.chunks: list[tuple[float, float, bool, float]] = []
        self.first_contact = math.nan
        self._last = None

    def __call__(self, context):
        if self._sampler is not None:
            self._sampler(context)
        t = context.get_time()
        now, cpu = time.perf_counter(), time.process_time()
        if self._last is None:
            self._last = (t, now, cpu)
        elif t >= self._last[0] + self._chunk - 1e-9:
            touching = _ContactForce(self._station, self._root, self._n_W) > CONTACT_N
            if touching and math.isnan(self.first_contact):
                self.first_contact = t
            t0, wall0, cpu0 = self._last
            self.chunks.append((t - t0, now - wall0, touching, cpu - cpu0))
            self._last = (t, now, cpu)
        return _NOTHING


def TimedLoop(scenario: Scenario, controller: str = "smooth", duration_s: float | None = None,
              chunk_s: float = 0.25, times: CallbackTimes | None = None,
              distance: str = "geometric") -> dict:
    """Runs the closed loop as ``grinding-sim`` does (one AdvanceTo) and times it per ``chunk_s``.

    ``distance`` is the source of D_wall ("camera": the controller samples the
    rendered image at ``camera.rate_hz`` and detects the marker). With
    ``times`` (a recording :class:`grinding.framework.callback_times.CallbackTimes`),
    the loop is built inside it, so every block's callbacks are timed, and
    the result has the per-period samples (``TickSampler``).

    Returns:
        Realtime factors (``_PhaseTiming``), the first contact time and, with
        ``times``, the ``sampler``, the ``loop`` and its ``context``.
    """
    if times is not None:
        with times:
            loop = BuildClosedLoop(scenario, controller=controller, distance=distance)
    else:
        loop = BuildClosedLoop(scenario, controller=controller, distance=distance)
    simulator = Simulator(loop.diagram)
    context = simulator.get_mutable_context()
    InitializeContext(loop.diagram, context, scenario)
    n_W = WallFacePose(scenario.wall).rotation().matrix()[:, 2]
    end = loop.path.duration + scenario.settle_time_s if duration_s is None else duration_s
    sampler = (TickSampler(times, 1.0 / scenario.control.rate_hz) if times is not None
               else None)
    timer = _ChunkTimer(loop.station, context, n_W, chunk_s, sampler)
    simulator.set_monitor(timer)
    simulator.Initialize()
    simulator.AdvanceTo(end)
    out = _PhaseTiming(timer.chunks)
    out["first_contact_chunk_end_s"] = timer.first_contact
    out["path_length_m"] = _WallPathLength(scenario)
    if times is not None:
        out["sampler"] = sampler
        out["loop"] = loop
        out["context"] = context
    return out


def _Fastest(measure, repeats: int) -> dict:
    """The run with the highest realtime factor of ``repeats`` calls of ``measure()``.

    Other work on a shared machine only ever slows a run down (the same code
    measured minutes apart varied by 10-50 % here), so the fastest run is the
    closest to what the code itself costs, as timeit's minimum is. Every
    run's factor is kept in the result's ``realtime_factors_of_repeats``.
    """
    runs = [measure() for _ in range(max(1, int(repeats)))]
    best = max(runs, key=lambda r: r["realtime_factor"])
    best["realtime_factors_of_repeats"] = [r["realtime_factor"] for r in runs]
    return best


def _WallPathLength(scenario: Scenario) -> float:
    p = np.asarray(scenario.task.waypoints_m, float)
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0


def PhysicsAlone(scenario: Scenario, duration_s: float, in_contact: bool,
                 chunk_s: float = 0.25) -> dict:
    """The station alone, its commands constant (see the module doc); realtime factor."""
    n_W = WallFacePose(scenario.wall).rotation().matrix()[:, 2]
    q0 = StartPose(scenario)
    if in_contact:
        x, y = scenario.task.waypoints_m[0]
        q0 = SolveToolOnWall(scenario, [x, y, 0.0])
    plant, h = MakeArmModel(scenario)
    pc = plant.CreateDefaultContext()
    plant.SetPositions(pc, q0)
    world = plant.world_frame()
    J = plant.CalcJacobianTranslationalVelocity(
        pc, JacobianWrtVariable.kV, h.tool_frame, np.zeros(3), world, world)
    tau = J.T @ (-scenario.task.force_N * n_W) if in_contact else np.zeros(7)
    _, k, d = JointImpedanceCommands(scenario)
    k, d = k.copy(), d.copy()
    k[list(POSITIONING_JOINTS)] = 1000.0
    d[list(POSITIONING_JOINTS)] = 0.7
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeGrindingStation(scenario))
    for name, value in (("joint_position_command", q0), ("joint_torque_command", tau),
                        ("joint_stiffness", k), ("joint_damping", d)):
        source = builder.AddNamedSystem(name, ConstantVectorSource(value))
        builder.Connect(source.get_output_port(), station.GetInputPort(name))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    InitializeContext(diagram, context, scenario)
    station_plant = station.GetSubsystemByName("plant")
    station_plant.SetPositions(station_plant.GetMyMutableContextFromRoot(context),
                               station_plant.GetModelInstanceByName(plant.GetModelInstanceName(
                                   h.arm)), q0)
    forces = []
    timer = _ChunkTimer(station, context, n_W, chunk_s)

    def monitor(ctx):
        before = len(timer.chunks)
        status = timer(ctx)
        if len(timer.chunks) > before:
            forces.append(_ContactForce(station, context, n_W))
        return status

    simulator.set_monitor(monitor)
    simulator.Initialize()
    simulator.AdvanceTo(duration_s)
    out = _PhaseTiming(timer.chunks)
    out["contact_force_mean_N"] = float(np.mean(forces))
    return out


def OverheadRatio(full: dict, physics_free: dict, physics_contact: dict) -> dict:
    """Full loop / physics alone, overall (weighted by the run's phases) and per phase."""
    wall_physics = (full["sim_time_s_free"] / physics_free["realtime_factor"]
                    + full["sim_time_s_contact"] / physics_contact["realtime_factor"])
    rtf_physics = full["sim_time_s"] / wall_physics
    cpu_physics = (full["sim_time_s_free"] / physics_free["realtime_factor_cpu"]
                   + full["sim_time_s_contact"] / physics_contact["realtime_factor_cpu"])
    return {
        "physics_realtime_factor_same_phases": rtf_physics,
        "overhead_ratio": full["realtime_factor"] / rtf_physics,
        "overhead_ratio_cpu": full["realtime_factor_cpu"] * cpu_physics / full["sim_time_s"],
        "overhead_ratio_free": full["realtime_factor_free"] / physics_free["realtime_factor"],
        "overhead_ratio_contact": (full["realtime_factor_contact"]
                                   / physics_contact["realtime_factor"]),
    }


# ---------------------------------------------------------------------------
# Cost: tick times inside the loop.


class TickSampler:
    """Turns a CallbackTimes' running totals into per-control-period samples, per group.

    A Simulator monitor (or called by one): at each control tick it closes
    one sample per group ("controller", "station"): the seconds their
    blocks' callbacks took since the previous tick, with the period's wall
    and process CPU time.
    """

    def __init__(self, times: CallbackTimes, period_s: float, before_step=None):
        self._times = times
        self._period = period_s
        self._before_step = before_step
        self._last = None
        self.samples: dict[str, list[float]] = defaultdict(list)
        self.block_samples: dict[str, list[float]] = defaultdict(list)  # per block key
        self.sample_times: list[float] = []
        self.period_wall: list[float] = []
        self.period_cpu: list[float] = []  # process CPU time per period: < wall when preempted

    def __call__(self, context):
        if self._before_step is not None:
            self._before_step(context)
        t = context.get_time()
        k = int(round(t / self._period))
        if abs(t - k * self._period) > 1e-9:
            return _NOTHING
        now, cpu = time.perf_counter(), time.process_time()
        totals = {group: self._times.GroupTotal(group) for group in ("controller", "station")}
        blocks = dict(self._times.totals)
        if self._last is not None and k > self._last[0]:
            for group, total in totals.items():
                self.samples[group].append(total - self._last[1][group])
            for key, total in blocks.items():
                self.block_samples[key].append(total - self._last[4].get(key, 0.0))
            self.sample_times.append(t)
            self.period_wall.append(now - self._last[2])
            self.period_cpu.append(cpu - self._last[3])
        if self._last is None or k > self._last[0]:
            self._last = (k, totals, now, cpu, blocks)
        return _NOTHING


def _Percentiles(samples_s, mask=None) -> dict:
    x = np.asarray(samples_s, float) * 1e6
    if mask is not None:
        x = x[np.asarray(mask, bool)]
    if x.size == 0:
        return {"p50_us": math.nan, "p99_us": math.nan, "max_us": math.nan, "n": 0}
    return {"p50_us": float(np.percentile(x, 50)), "p99_us": float(np.percentile(x, 99)),
            "max_us": float(np.max(x)), "n": int(x.size)}


def TickTimes(scenario: Scenario, controller: str, duration_s: float,
              distance: str = "geometric") -> dict:
    """Controller (and station Python) time per control period inside the running loop.

    Every block's callbacks go through the project's hook
    (``grinding.framework.callback_times``): the loop is built while a CallbackTimes
    records, and each period's sample is the sum of a group's callbacks'
    own times (nested callbacks of other blocks excluded).
    """
    times = CallbackTimes()
    run = TimedLoop(scenario, controller, duration_s, times=times, distance=distance)
    sampler = run["sampler"]
    t = np.asarray(sampler.sample_times)
    contact = (t >= run["first_contact_chunk_end_s"]
               if math.isfinite(run["first_contact_chunk_end_s"]) else np.zeros(t.size, bool))
    ctrl, station = sampler.samples["controller"], sampler.samples["station"]
    wall = np.asarray(sampler.period_wall)
    # Periods in which this process kept its core (CPU >= 95 % of wall): no preemption inside.
    alone = np.asarray(sampler.period_cpu) >= 0.95 * wall
    periods = max(len(ctrl), 1)
    out = {
        "controller": _Percentiles(ctrl), "controller_contact": _Percentiles(ctrl, contact),
        "controller_uncontended": _Percentiles(ctrl, alone),
        "station_python": _Percentiles(station),
        "period_wall": _Percentiles(wall),
        "callbacks_per_period": times.GroupCalls("controller") / periods,
        "station_callbacks_per_period": times.GroupCalls("station") / periods,
        # Mean time per control period of each block's own callbacks [us], and
        # their number per period.
        "blocks_us_per_period": {
            key: 1e6 * total / periods
            for key, total in sorted(times.totals.items(), key=lambda kv: -kv[1])},
        "blocks_calls_per_period": {
            key: times.calls[key] / periods
            for key, _ in sorted(times.totals.items(), key=lambda kv: -kv[1])},
        # Each block's median time per period [us]: preemption, which inflates
        # the means on a loaded machine, hardly moves it.
        "blocks_p50_us_per_period": {
            key: float(np.percentile(np.asarray(sampler.block_samples[key]) * 1e6, 50))
            if sampler.block_samples[key] else math.nan
            for key, _ in sorted(times.totals.items(), key=lambda kv: -kv[1])},
        "mean_share": {
            "controller_python": float(np.sum(ctrl) / np.sum(wall)),
            "station_python": float(np.sum(station) / np.sum(wall)),
            "rest (C++ plant, contact solver, framework, logger)":
                float(1.0 - (np.sum(ctrl) + np.sum(station)) / np.sum(wall)),
        },
        "realtime_factor_instrumented": run["realtime_factor"],
        "cpu_share": run["cpu_share"],
    }
    if distance == "geometric":  # the controller alone needs no image then
        out["isolated"] = IsolatedTicks(scenario, controller, run.pop("loop"),
                                        run.pop("context"), min(1.0, duration_s))
    return out


def IsolatedTicks(scenario: Scenario, controller: str, loop, loop_context,
                  duration_s: float = 1.0) -> dict:
    """The controller alone, its inputs from the loop's last state, nudged as the cell's change.

    q and v change at each plant step (``plant.time_step``), the F/T sample
    at the sensor's rate.
    """
    times = CallbackTimes()
    with times:
        dut = MakeController(scenario, controller=controller)
    context = dut.CreateDefaultContext()
    InitializeContext(dut, context, scenario)
    station_context = loop.station.GetMyContextFromRoot(loop_context)
    values = {name: loop.station.GetOutputPort(name).Eval(station_context).copy()
              for name in ("joint_position_measured", "joint_velocity_estimated", "ft_wrench_S")}
    ports = {name: dut.GetInputPort(name) for name in values}
    for name, port in ports.items():
        port.FixValue(context, values[name])
    rng = np.random.default_rng(0)

    plant_step = scenario.plant.time_step

    def nudge(ctx):  # new measurements when the cell would give them
        t = ctx.get_time()
        stepped = abs(t / plant_step - round(t / plant_step)) < 1e-6
        for name, port in ports.items():
            if stepped or name == "ft_wrench_S":
                port.FixValue(ctx, values[name] + 1e-7 * rng.standard_normal(values[name].size))

    simulator = Simulator(dut, context)
    sampler = TickSampler(times, 1.0 / scenario.control.rate_hz, nudge)
    simulator.set_monitor(sampler)
    # The controller alone has no plant step: step at the sensor's rate explicitly.
    simulator.Initialize()
    step = 1.0 / scenario.ft_sensor.rate_hz
    t = context.get_time()
    while t < duration_s - 1e-9:
        t += step
        simulator.AdvanceTo(t)
    return _Percentiles(sampler.samples["controller"])


def WrapperOverhead(n: int = 20000) -> float:
    """Wall time one timed callback adds [us] (the instrumentation's own cost)."""
    times = CallbackTimes()

    def noop():
        return None

    wrapped = times.Wrap("controller:noop", noop)
    start = time.perf_counter()
    for _ in range(n):
        noop()
    bare = time.perf_counter() - start
    start = time.perf_counter()
    for _ in range(n):
        wrapped()
    return (time.perf_counter() - start - bare) / n * 1e6


def CallbackFloor(blocks: int = 10, duration_s: float = 2.0, period_s: float = 0.002) -> float:
    """pydrake's cost of one minimal Python callback inside a running Simulator [us].

    A chain of ``blocks`` LeafSystems, each with a periodic discrete update
    that reads one 7-vector input and writes its 7-vector state, and a vector
    output computed from its state (prerequisites declared), run for
    ``duration_s``: wall time / (2 ``blocks`` callbacks per period). It is the
    floor of a tick made of Python blocks: their callbacks per period times it.
    """
    class Minimal(LeafSystem):
        def __init__(self):
            super().__init__()
            self._u = self.DeclareVectorInputPort("u", 7)
            self._x = self.DeclareDiscreteState(7)
            self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
            self.DeclareVectorOutputPort("y", 7, self._calc,
                                         prerequisites_of_calc={self.xd_ticket()})

        def _update(self, context, discrete_state):
            discrete_state.get_mutable_vector(self._x).SetFromVector(self._u.Eval(context))

        def _calc(self, context, output):
            output.SetFromVector(context.get_discrete_state(self._x).get_value())

    builder = DiagramBuilder()
    previous = builder.AddSystem(ConstantVectorSource(np.ones(7))).get_output_port()
    for _ in range(blocks):
        block = builder.AddSystem(Minimal())
        builder.Connect(previous, block.get_input_port())
        previous = block.get_output_port()
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(duration_s)
    wall = time.perf_counter() - start
    return 1e6 * wall / (round(duration_s / period_s) * 2 * blocks)


def ColdCacheCost(scenario: Scenario, repeats: int = 2000, sweep_MB: float = 32.0) -> dict:
    """DirectKinematics's calculation alone [us]: back to back, and after a sweep of memory.

    The controller's arm kinematics (:class:`grinding.control.opspace.ArmKinematicsCalculator`,
    the pydrake calls and their numpy assembly, as its block runs them) at a
    fixed state, ``repeats`` times: back to back (every cache of the core hot)
    and each after reading ``sweep_MB`` of memory (larger than the core's
    L2, as a plant step's contact solver and the other blocks' work are in
    the loop). The ratio is what a block pays in the loop for running once
    per tick among everything else, whatever it computes.
    """
    model = ArmModel(scenario)
    calculator, plant = ArmKinematicsCalculator(model), model.plant
    context = plant.CreateDefaultContext()
    q, v = model.q0 + 0.01, np.full(7, 0.1)
    sweep = np.ones(int(sweep_MB * 2**20 / 8))

    def once() -> float:
        start = time.perf_counter()
        plant.SetPositions(context, q)
        plant.SetVelocities(context, v)
        calculator.Calc(context, v)
        return time.perf_counter() - start

    once()
    hot = np.median([once() for _ in range(repeats)])
    cold = []
    for _ in range(repeats):
        sweep.sum()
        cold.append(once())
    return {"hot_us": 1e6 * float(hot), "after_sweep_us": 1e6 * float(np.median(cold)),
            "sweep_MB": sweep_MB}


# ---------------------------------------------------------------------------
# Where the time goes.


def ProfileRun(scenario: Scenario, duration_s: float, top: int = 20) -> dict:
    """cProfile of the closed loop's first ``duration_s``: top functions, self time per module."""
    profile = cProfile.Profile()
    profile.enable()
    run = TimedLoop(scenario, "smooth", duration_s)
    profile.disable()
    stats = pstats.Stats(profile)
    total = sum(entry[2] for entry in stats.stats.values())  # self time of everything

    root = str(ModelsDir().parent) + "/"

    def short(filename):
        filename = filename.replace(root, "")
        return filename.split("site-packages/", 1)[-1]

    def name(func):
        filename, line, function = func
        return f"{short(filename)}:{line}({function})" if filename != "~" else function

    entries = [(name(func), calls, tottime, cumtime)
               for func, (_, calls, tottime, cumtime, _) in stats.stats.items()]
    by_module = defaultdict(float)
    for (filename, _, function), (_, _, tottime, _, _) in stats.stats.items():
        if filename == "~":
            key = f"built-in {function}"
            key = ("C++ inside Simulator.AdvanceTo (plant, contact solver, framework)"
                   if "AdvanceTo" in function else key)
        else:
            key = short(filename)
            if "numpy" in key:
                key = "numpy (all modules)"
            elif "pydrake" in key:
                key = "pydrake Python wrappers"
        by_module[key] += tottime

    def rows(key):
        return [{"function": f, "calls": c, "self_s": s, "cumulative_s": cu}
                for f, c, s, cu in sorted(entries, key=key, reverse=True)[:top]]

    return {
        "duration_s": duration_s, "wall_time_s": run["wall_time_s"], "total_self_s": total,
        "realtime_factor_profiled": run["realtime_factor"],
        "by_self_time": rows(lambda e: e[2]), "by_cumulative_time": rows(lambda e: e[3]),
        "by_module": [{"module": k, "self_s": v, "share": v / total}
                      for k, v in sorted(by_module.items(), key=lambda kv: -kv[1])[:top]],
    }


# ---------------------------------------------------------------------------
# The whole benchmark.


def RunBench(quick: bool = False, jobs: int = 1, controllers=CONTROLLER_NAMES,
             speeds_mm_s=SPEEDS_MM_S, echo=print, runs_dir: Path = Path("runs") / "bench"
             ) -> dict:
    """Runs the comparison and the cost measurements; returns the results (JSON-able).

    The comparison's runs (grinding.evaluation.contact_quality) go into
    ``runs_dir``, ``jobs`` at a time.
    """
    started = time.perf_counter()
    load_start = os.getloadavg()
    paper = LoadScenario(overrides=["camera.enabled=false"])
    paper_speed = 1000.0 * paper.task.approach_speed_m_per_s
    rows = _QualityRuns(quick, jobs, controllers, speeds_mm_s, paper_speed, echo, runs_dir)
    results = {"quick": quick, "paper_approach_speed_mm_s": paper_speed,
               "quality": rows}
    d_window = 0.5 if quick else 12.0
    repeats = 1 if quick else COST_REPEATS
    cost, full, physics = _CostDefault(paper, quick, repeats, echo)
    cost["ticks"] = _CostTicks(paper, d_window, echo)
    cost["path_length"] = _CostPathLength(paper, quick, full, physics, echo)
    cost["camera"] = _CostCamera(quick, d_window, repeats, cost, full, physics, echo)
    cost["hardware_1khz"] = _CostHardware(quick, echo)
    results["cost"] = cost

    echo("where the time goes: cProfile")
    results["profile"] = ProfileRun(paper, d_window)
    results["bench_wall_time_s"] = time.perf_counter() - started
    results["machine"] = {"cpus": os.cpu_count(), "load_average_1min_start": load_start[0],
                          "load_average_1min_end": os.getloadavg()[0]}
    results["targets"] = [t.Row() for t in Targets(results)]
    return results


def _QualityRuns(quick: bool, jobs: int, controllers, speeds_mm_s, paper_speed: float, echo,
                 runs_dir: Path) -> list[dict]:
    """Section 1: every variant of ``controllers`` at each speed (``Short``)."""
    speeds = sorted(set(speeds_mm_s) | ({paper_speed} if not quick else set()))
    overrides = ["camera.enabled=false"]
    dwell = 2.5
    if quick:  # a 15 mm approach, a 5 mm stroke, a 0.2 s force ramp
        speeds = [50.0]
        overrides += ["task.waypoints_m=[[-0.06, 0.0], [-0.055, 0.0]]", "task.ramp_time_s=0.2",
                      "task.start_distance_m=0.015"]
        dwell = 0.5
    variants = [v for v in VARIANTS if v[1] in controllers]
    echo(f"contact quality: {len(variants)} variants x speeds {speeds} mm/s (Short)")
    return RunContactQuality(runs_dir, speeds, variants, overrides, dwell, jobs, echo)


def _CostDefault(paper: Scenario, quick: bool, repeats: int, echo
                 ) -> tuple[dict, dict, tuple[dict, dict]]:
    """The default run's realtime factors, the physics alone's, the overhead ratio.

    Returns:
        (the cost's first entries, the default run, (physics free, in contact)).
    """
    d_full = 1.0 if quick else None  # the whole default run
    d_phys = (0.25, 0.5) if quick else (2.0, 5.0)
    echo(f"cost: the default scenario (Paper, geometric distance), the fastest of {repeats}")
    full = _Fastest(lambda: TimedLoop(paper, "smooth", d_full), repeats)
    phys_free = _Fastest(lambda: PhysicsAlone(paper, d_phys[0], in_contact=False), repeats)
    phys_contact = _Fastest(lambda: PhysicsAlone(paper, d_phys[1], in_contact=True), repeats)
    cost = {"default": full, "physics_free": phys_free, "physics_contact": phys_contact}
    cost.update(OverheadRatio(full, phys_free, phys_contact))
    echo(f"  realtime factor {full['realtime_factor']:.2f} (free "
         f"{full['realtime_factor_free']:.2f}, contact {full['realtime_factor_contact']:.2f}); "
         "physics alone free "
         f"{phys_free['realtime_factor']:.2f}, contact {phys_contact['realtime_factor']:.2f}; "
         f"overhead ratio {cost['overhead_ratio']:.2f}")
    return cost, full, (phys_free, phys_contact)


def _CostTicks(paper: Scenario, d_window: float, echo) -> dict:
    """The controller's tick inside the loop, the hook's and pydrake's floors, the caches."""
    echo("cost: controller tick inside the loop")
    ticks = TickTimes(paper, "smooth", d_window)
    ticks["wrapper_overhead_us_per_callback"] = WrapperOverhead()
    ticks["pydrake_floor_us_per_callback"] = CallbackFloor()
    ticks["cold_cache"] = ColdCacheCost(paper)
    echo(f"  tick p50 {ticks['controller']['p50_us']:.0f} us, p99 "
         f"{ticks['controller']['p99_us']:.0f} us (isolated p50 "
         f"{ticks['isolated']['p50_us']:.0f}, p99 {ticks['isolated']['p99_us']:.0f} us)")
    return ticks


def _CostPathLength(paper: Scenario, quick: bool, full: dict, physics: tuple[dict, dict],
                    echo) -> list[dict]:
    """The realtime factor against the path's length (the default run is the whole path)."""
    echo("cost: path length")
    lengths = []
    for label, waypoints in (("Short stroke", [[-0.06, 0.0], [-0.03, 0.0]]),
                             ("first two waypoints", paper.task.waypoints_m[:2]),
                             ("whole path (default)", None)):
        if waypoints is None:
            run = full
        else:
            scenario = LoadScenario(overrides=["camera.enabled=false",
                                                f"task.waypoints_m={json.dumps(waypoints)}"])
            run = TimedLoop(scenario, "smooth", 0.5 if quick else None)
        lengths.append({"path": label, "path_length_m": run["path_length_m"],
                        **{k: run[k] for k in ("sim_time_s", "realtime_factor",
                                               "realtime_factor_free",
                                               "realtime_factor_contact")},
                        **OverheadRatio(run, *physics)})
        echo(f"  {label}: {run['path_length_m']:.2f} m, realtime factor "
             f"{run['realtime_factor']:.2f}")
    return lengths


def _CostCamera(quick: bool, d_window: float, repeats: int, cost: dict, full: dict,
                physics: tuple[dict, dict], echo) -> list[dict]:
    """The realtime factor with D_wall from the camera at each rate, and its tick.

    The tick with the camera distance goes into ``cost["ticks"]``.
    """
    echo("cost: camera (D_wall from the camera: the controller renders and detects each frame)")
    cameras = [{"camera_rate_hz": None, "distance": "geometric",
                **{k: full[k] for k in ("sim_time_s", "realtime_factor", "realtime_factor_free",
                                        "realtime_factor_contact")},
                "overhead_ratio": cost["overhead_ratio"]}]
    for rate in ((30.0,) if quick else (10.0, 30.0, 60.0)):
        scenario = LoadScenario(overrides=["camera.enabled=true", f"camera.rate_hz={rate}"])
        whole = rate == 30.0 and not quick  # the default camera: the whole run (target)
        run = _Fastest(lambda s=scenario, w=whole: TimedLoop(
            s, "smooth", None if w else d_window, distance="camera"), repeats if whole else 1)
        cameras.append({"camera_rate_hz": rate, "distance": "camera",
                        **{k: run[k] for k in ("sim_time_s", "realtime_factor",
                                               "realtime_factor_free",
                                               "realtime_factor_contact",
                                               "realtime_factors_of_repeats")},
                        "overhead_ratio": OverheadRatio(run, *physics)["overhead_ratio"]})
        echo(f"  camera {rate:.0f} Hz: realtime factor {run['realtime_factor']:.2f} over "
             f"{run['sim_time_s']:.1f} s")
    camera_ticks = TickTimes(LoadScenario(overrides=["camera.enabled=true"]), "smooth",
                             d_window, distance="camera")
    ticks = cost["ticks"]
    ticks["camera_30hz"] = camera_ticks["controller"]
    ticks["camera_30hz_blocks_us_per_period"] = camera_ticks["blocks_us_per_period"]
    echo(f"  tick with the camera distance: p50 {camera_ticks['controller']['p50_us']:.0f} us, "
         f"p99 {camera_ticks['controller']['p99_us']:.0f} us")
    return cameras


def _CostHardware(quick: bool, echo) -> dict:
    """The hardware path's tick at a 1 ms FRI cycle (:func:`HardwareTicks`)."""
    echo("cost: the hardware path at a 1 ms FRI cycle (lockstep loopback, GC frozen)")
    hw = HardwareTicks(1000.0, 0.001, 0.5 if quick else 8.0)
    echo(f"  tick p50 {1e6 * hw['controller_tick_s'][0]:.0f} us, p99 "
         f"{1e6 * hw['controller_tick_s'][1]:.0f} us, max "
         f"{1e6 * hw['controller_tick_max_s']:.0f} us (CPU time p50 "
         f"{1e6 * hw['controller_tick_cpu_s'][0]:.0f} us, p99 "
         f"{1e6 * hw['controller_tick_cpu_s'][1]:.0f} us); {hw['misses']} misses")
    return hw


@dataclass(frozen=True)
class Target:
    """A cost target: what was measured and the bound it should keep, each written once.

    Its row in ``results.json`` (:meth:`Row`) is {"target": name, "measured":
    value, "goal": "<op> <goal>", "met": met}.
    """

    name: str
    value: float  # the measured value (NaN: not measured, never met)
    op: str  # ">=" or "<="
    goal: float

    def __post_init__(self):
        if self.op not in (">=", "<="):
            raise ValueError(f"target '{self.name}': op must be '>=' or '<=', got '{self.op}'")

    @property
    def met(self) -> bool:
        """Whether the value keeps the bound (NaN never does)."""
        return bool(self.value >= self.goal if self.op == ">=" else self.value <= self.goal)

    def Row(self) -> dict:
        """The target as ``results.json`` holds it."""
        return {"target": self.name, "measured": self.value, "goal": f"{self.op} {self.goal:g}",
                "met": self.met}


def Targets(results: dict) -> list[Target]:
    """The cost targets, measured (none is asserted anywhere; the touch-down's are the
    impact study's, grinding.evaluation.impact_study.TARGETS)."""
    cost = results["cost"]
    camera = next((c for c in cost["camera"] if c["camera_rate_hz"] == 30.0), None)
    tick = cost["ticks"]["controller"]
    hw = cost["hardware_1khz"]
    return [
        Target("default scenario realtime factor, geometric distance",
               cost["default"]["realtime_factor"], ">=", 2),
        Target("default scenario realtime factor, camera on (camera distance, 30 Hz)",
               camera["realtime_factor"] if camera else math.nan, ">=", 1),
        Target("controller tick p50 inside the loop [us]", tick["p50_us"], "<=", 250),
        Target("controller tick p99 inside the loop [us]", tick["p99_us"], "<=", 400),
        Target("controller overhead: full loop / physics alone", cost["overhead_ratio"],
               ">=", 0.6),
        Target("hardware path, 1 ms FRI cycle: controller tick p99 [us] (GC frozen)",
               1e6 * hw["controller_tick_s"][1], "<=", 500),
        Target("hardware path, 1 ms FRI cycle: controller tick max [us] (GC frozen)",
               1e6 * hw["controller_tick_max_s"], "<=", 1000),
    ]


def HardwareTicks(rate_hz: float, cycle_s: float, duration_s: float) -> dict:
    """The lockstep hardware loopback's controller tick (``Short``, camera off) at one FRI cycle.

    The chain of ``grinding-sim --hardware-loopback`` (controller -> LCM memq
    -> bridge -> FRI UDP on 127.0.0.1 -> simulated KRC), its GC frozen after
    the setup. The tick is the controller's work for one status message
    (``LcmControllerLoop``: advance to its time, the tick's updates, the
    command's publish); p50, p99 and the maximum over every FRI cycle, with
    the bridge's reply latency and the KRC's UDP round trip
    (``benchmarks/hardware_latency.py`` prints them).
    """
    s = LoadScenario(name="Short", overrides=[
        "camera.enabled=false", f"control.rate_hz={rate_hz}",
        f"hardware.fri_cycle_s={cycle_s}", f"plant.time_step={min(cycle_s, 0.002)}"])
    m, _ = RunHardwareLoopback(s, None, replay=False, figures=False, progress=False,
                               duration_s=duration_s)
    return {
        "rate_hz": rate_hz, "fri_cycle_s": cycle_s, "cycles": m["krc_cycles"],
        "misses": m["krc_misses"], "holds": m["bridge_holds"],
        "realtime_factor": m["realtime_factor"],
        "controller_tick_s": (m["controller_tick_p50_s"], m["controller_tick_p99_s"]),
        "controller_tick_max_s": m["controller_tick_max_s"],
        "controller_tick_cpu_s": (m["controller_tick_cpu_p50_s"], m["controller_tick_cpu_p99_s"]),
        "controller_tick_cpu_max_s": m["controller_tick_cpu_max_s"],
        "bridge_reply_s": (m["bridge_reply_latency_p50_s"], m["bridge_reply_latency_p99_s"]),
        "krc_round_trip_s": (m["krc_round_trip_p50_s"], m["krc_round_trip_p99_s"]),
    }


def WriteResults(results: dict, out_dir: Path) -> None:
    """results.json, results.md and impact_vs_speed.png into ``out_dir``, each atomically."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    WriteStrictJson(out_dir / "results.json", results, indent=1)
    with AtomicPath(out_dir / "impact_vs_speed.png") as tmp:
        ImpactPlot(results["quality"], tmp)
    WriteText(out_dir / "results.md", Markdown(results))
