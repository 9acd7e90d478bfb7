"""The controller's structure: its callbacks per period, its latency, its blocks' contexts.

- Every controller runs at most one Python callback per block and tick (the
  F/T path's blocks once per F/T sample), counted through the blocks' own
  hook (``grinding.framework.callback_times``, counting only: nothing is timed).
- A step in each measurement (q, v, the F/T wrench) taken before a control
  tick reaches the torque command of that very tick (no period added).
- Every block gives independent answers in two contexts, and a block with a
  model keeps its plant context in its own Context.
"""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from conftest import contact_pose, quiet_scenario
from grinding.cell.kuka_driver import EmulatedKukaDriver
from grinding.config import RemovalUpdatePeriod
from grinding.control.baselines import (
    CartesianImpedance,
    ContactSwitch,
    NormalAdmittance,
    ResolvedRateIK,
    WallClampedReference,
)
from grinding.control.finite_guard import FiniteGuard
from grinding.control.force_loop import ForceLoop
from grinding.control.force_sensing import (
    GeometricWallDistance,
    NormalForceEstimate,
    WallForceFilter,
)
from grinding.control.opspace import (
    DYNAMICS_LAYOUT,
    ArmKinematics,
    DirectKinematics,
    OperationalSpaceCombiner,
    PositionLoopSystem,
)
from grinding.control.safety import SafetySupervisor
from grinding.control.trajectory import MakePath, TrajectoryGenerator
from grinding.control.transition import TransitionSelector
from grinding.control.wrist_impedance import WristImpedance, WristMomentCompensation
from grinding.diagrams.closed_loop import BuildClosedLoop
from grinding.diagrams.controller import MakeController
from grinding.diagrams.station import InitializeContext
from grinding.framework.callback_times import CallbackTimes
from grinding.model.arm_model import ArmModel
from grinding.model.cell_model import MakeArmModel, WallFacePose
from grinding.model.kinematics import StartPose

PERIOD = 0.002

# Python callbacks per control period, per block, in the running closed loop.
# The wall-force estimate runs at the F/T's 1 kHz (two samples per period); the
# wrist's constant stiffness and damping are computed once per Context, not per tick;
# the wrist-moment compensation (off by default) adds one.
COMMON = {"LastFinite": 1, "DirectKinematics": 1, "TrajectoryGenerator": 1,
          "GeometricWallDistance": 1, "WallForceEstimate": 2, "WristImpedance": 1,
          "SafetyCheck": 1}
CALLBACKS = {
    # The smooth transition's D_wall estimate and approach schedule (ours) add two.
    "smooth": {**COMMON, "WallDistanceLaw": 1, "TransitionLatch": 1,
               "ApproachSpeedLimit": 1, "ForceLoopLaw": 1, "OperationalSpaceCombiner": 1},
    "hard-switch": {**COMMON, "ContactLatch": 1, "ForceLoopLaw": 1,
                    "OperationalSpaceCombiner": 1},
    "impedance": {**COMMON, "ContactLatch": 1, "WallClampedSetpointLaw": 1,
                  "CartesianImpedanceLaw": 1},
    "admittance": {**COMMON, "ContactLatch": 1, "NormalAdmittanceLaw": 1,
                   "ResolvedRateStep": 1},
}
# The station's: the KRC's law and its external torques in one, the F/T's weld reaction,
# the process force (one per plant step: the plant steps at the control period).
STATION = {"KukaJointImpedance": 1, "WeldWrench": 1, "GrindingProcess": 1}


@pytest.mark.parametrize("compensation", [False, True])
@pytest.mark.parametrize("controller", list(CALLBACKS))
def test_one_python_callback_per_block_and_tick(controller, compensation):
    s = quiet_scenario(f"gains.wrist_moment_compensation={str(compensation).lower()}",
                       name="Short")
    counts = CallbackTimes(clock=None)  # counts only
    with counts:
        loop = BuildClosedLoop(s, controller=controller)
    simulator = Simulator(loop.diagram)
    context = simulator.get_mutable_context()
    InitializeContext(loop.diagram, context, s)
    simulator.Initialize()
    simulator.AdvanceTo(0.1 + 1e-4)  # past the start (the constant ports, computed once)
    before = dict(counts.calls)
    periods = 100
    simulator.AdvanceTo(0.1 + periods * PERIOD + 1e-4)
    per_period = {key.split(":")[1]: (counts.calls[key] - before.get(key, 0)) / periods
                  for key in counts.calls}
    per_period = {key: n for key, n in per_period.items() if n}
    own = {**CALLBACKS[controller], **({"WristMomentCompensation": 1} if compensation else {})}
    # The removal map updates at its own, slower period.
    removal_updates = per_period.pop("MaterialRemoval", 0.0) * periods
    assert removal_updates == pytest.approx(periods * PERIOD / RemovalUpdatePeriod(s), abs=1)
    assert per_period == {**own, **STATION}
    # The controller diagram's count per period, from its structure.
    total = (13 if controller == "smooth" else 11) + compensation
    assert sum(own.values()) == total
    assert counts.GroupCalls("controller") == pytest.approx(
        sum(before.get(k, 0) for k in before if k.startswith("controller:")) + total * periods)


def test_the_camera_controller_adds_its_frames_and_distances():
    s = quiet_scenario("camera.enabled=true", name="Short")
    counts = CallbackTimes(clock=None)
    with counts:
        loop = BuildClosedLoop(s, distance="camera")
    simulator = Simulator(loop.diagram)
    context = simulator.get_mutable_context()
    InitializeContext(loop.diagram, context, s)
    simulator.Initialize()
    simulator.AdvanceTo(0.1 + 1e-4)
    before = dict(counts.calls)
    periods = 50
    simulator.AdvanceTo(0.1 + periods * PERIOD + 1e-4)

    def per_period(name):
        key = f"controller:{name}"
        return (counts.calls[key] - before.get(key, 0)) / periods

    # Per control tick: the distances and the stop (its own callback: it depends on the
    # latch, which depends on D_wall); per frame (30 Hz, between ticks), the frame's
    # update, which reads the latch, whose estimate of D_wall answers from its tick's
    # offset without reading the distance again.
    assert per_period("CameraDistanceEstimator") == pytest.approx(
        2 + s.camera.rate_hz * PERIOD, abs=0.03)
    assert per_period("TransitionLatch") == pytest.approx(1 + s.camera.rate_hz * PERIOD,
                                                          abs=0.03)
    assert per_period("SafetyCheck") == 1.0
    assert "controller:GeometricWallDistance" not in counts.calls


def _controller(overrides=(), controller="smooth"):
    s = quiet_scenario(*overrides)
    dut = MakeController(s, controller=controller)
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    InitializeContext(dut, context, s)
    q = StartPose(s)
    inputs = {"joint_position_measured": q, "joint_velocity_estimated": np.full(7, 0.01),
              "ft_wrench_S": np.array([0.0, 0.0, 0.0, 0.0, 0.0, -30.0])}
    for name, value in inputs.items():
        dut.GetInputPort(name).FixValue(context, value)
    simulator.Initialize()
    return dut, simulator, context, inputs


@pytest.mark.parametrize("name, step, overrides", [
    ("joint_position_measured", np.r_[0.002, 0.0, 0.0, -0.003, 0.0, 0.0, 0.0], ()),
    ("joint_velocity_estimated", np.r_[0.01, -0.02, 0.0, 0.03, 0.0, 0.0, 0.0], ()),
    # The paper's force loop only feeds the force back from the contact on; with one
    # sample averaged, a 20 N step is a felt contact: the latch closes at that tick.
    ("ft_wrench_S", np.r_[0.0, 0.0, 0.0, 0.0, 0.0, -20.0], ("gains.filter_samples=1",)),
    # Eq. 7 as printed feeds it back at all times, through the moving average.
    ("ft_wrench_S", np.r_[0.0, 0.0, 0.0, 0.0, 0.0, -20.0], ("gains.force_feedback=eq7",)),
])
def test_a_measurement_reaches_the_command_of_its_own_tick(name, step, overrides):
    runs = []
    for stepped in (False, True):
        dut, simulator, context, inputs = _controller(overrides)
        simulator.AdvanceTo(0.0101)  # the tick at 0.010 is done
        if stepped:
            dut.GetInputPort(name).FixValue(context, inputs[name] + step)
        tau = dut.GetOutputPort("joint_torque_command")
        simulator.AdvanceTo(0.0119)  # before the tick at 0.012: the command of 0.010
        before = tau.Eval(context).copy()
        simulator.AdvanceTo(0.0121)  # the command sent from the tick at 0.012 on
        runs.append((before, tau.Eval(context).copy()))
    (before_0, at_0), (before_1, at_1) = runs
    np.testing.assert_array_equal(before_1, before_0)  # held: nothing between ticks
    assert np.max(np.abs(at_1 - at_0)) > 1e-6  # the tick's own measurement is in


def _Eval(dut, context):
    return [dut.get_output_port(i).Eval(context).copy() for i in range(dut.num_output_ports())
            if dut.get_output_port(i).get_data_type().name == "kVectorValued"]


def _Fix(dut, context, values):
    for name, value in values.items():
        dut.GetInputPort(name).FixValue(context, np.asarray(value, float))


def _Blocks(s, model, rng):
    """(block, inputs A, inputs B) for every block with vector inputs."""
    q = StartPose(s)
    qa, qb = q + rng.uniform(-0.2, 0.2, 7), q + rng.uniform(-0.2, 0.2, 7)
    va, vb = rng.normal(scale=0.1, size=7), rng.normal(scale=0.1, size=7)
    n = WallFacePose(s.wall).rotation().matrix()[:, 2]
    dyn_size = sum(size for _, size in DYNAMICS_LAYOUT)
    kin = ArmKinematics(model)
    kin_context = kin.CreateDefaultContext()

    def dynamics(q, v):
        _Fix(kin, kin_context, {"q": q, "v": v})
        return kin.GetOutputPort("dynamics").Eval(kin_context).copy()

    def R_WB(q):
        _Fix(kin, kin_context, {"q": q, "v": np.zeros(7)})
        return kin.GetOutputPort("R_WB").Eval(kin_context).copy()

    v3 = lambda: rng.normal(size=3)  # noqa: E731
    path = MakePath(s, model)
    plant, handles = MakeArmModel(s)
    wrench = lambda: rng.normal(size=6) * 10  # noqa: E731
    blocks = [
        (FiniteGuard(7, 500.0, q), {"u": qa}, {"u": qb}),
        (DirectKinematics(model), {"q": qa, "v": va}, {"q": qb, "v": vb}),
        (ArmKinematics(model), {"q": qa, "v": va}, {"q": qb, "v": vb}),
        (PositionLoopSystem(1000.0, 60.0),
         {k: v3() for k in ("r_d", "r_d_dot", "r_d_ddot", "P_res", "V_res")},
         {k: v3() for k in ("r_d", "r_d_dot", "r_d_ddot", "P_res", "V_res")}),
        (OperationalSpaceCombiner(s, model),
         {"dynamics": dynamics(qa, va), "alpha_v": v3(), "S_f": [0.3], "F_cmd": [20.0]},
         {"dynamics": dynamics(qb, vb), "alpha_v": v3(), "S_f": [0.9], "F_cmd": [70.0]}),
        (WristImpedance(s, model), {"q": qa, "R_WB": R_WB(qa)}, {"q": qb, "R_WB": R_WB(qb)}),
        (WristMomentCompensation(),
         {"F_lateral_W": v3(), "p_wrist_W": v3(), "p_disc_W": v3(),
          "J_w_wrist": rng.normal(size=9)},
         {"F_lateral_W": v3(), "p_wrist_W": v3(), "p_disc_W": v3(),
          "J_w_wrist": rng.normal(size=9)}),
        (NormalForceEstimate(s), {"wrench_S": wrench(), "R_WS": np.eye(3).ravel(),
                                  "v_disc_W": v3()},
         {"wrench_S": wrench(), "R_WS": R_WB(qb), "v_disc_W": v3()}),
        (WallForceFilter(s, 5, 1000.0), {"F_wall_W": v3()}, {"F_wall_W": v3()}),
        (GeometricWallDistance(s), {"p_disc_W": v3(), "tool_axis_W": -n, "noise": [0.1]},
         {"p_disc_W": v3(), "tool_axis_W": -n, "noise": [-0.3]}),
        (TransitionSelector(0.01, 0.0005, 0.05, 1.5, 500.0), {"D_wall": [0.03], "F_normal": [0.]},
         {"D_wall": [0.01], "F_normal": [2.0]}),
        (ForceLoop(80.0, 1.0, 0.0, 1.2, 3000.0, 500.0),
         {"t_impact": [0.0], "t_contact": [0.0], "F_filtered": [30.0], "v_normal": [0.01]},
         {"t_impact": [math.inf], "t_contact": [math.inf], "F_filtered": [5.0],
          "v_normal": [-0.02]}),
        (ContactSwitch(1.5, 500.0), {"F_normal": [0.5]}, {"F_normal": [3.0]}),
        (WallClampedReference(WallFacePose(s.wall).translation(), n, 0.3, 12000.0, 80.0, 0.005),
         {"r_d": v3(), "r_d_dot": v3()}, {"r_d": v3(), "r_d_dot": v3()}),
        (CartesianImpedance(model, n, 12000.0, 720.0),
         {"dynamics": dynamics(qa, va), "r_ref": v3(), "r_ref_dot": v3(), "P_res": v3(),
          "V_res": v3()},
         {"dynamics": dynamics(qb, vb), "r_ref": v3(), "r_ref_dot": v3(), "P_res": v3(),
          "V_res": v3()}),
        (NormalAdmittance(n, 10.0, 1000.0, 80.0, 1.0, 0.0, 500.0),
         {"r_d": v3(), "F_filtered": [10.0], "t_impact": [0.0]},
         {"r_d": v3(), "F_filtered": [60.0], "t_impact": [math.inf]}),
        (ResolvedRateIK(model, 0.001, 500.0), {"r_ref": v3()}, {"r_ref": v3()}),
        (EmulatedKukaDriver(plant, handles, np.full(7, 1e3), "gravity_coriolis"),
         {"state": np.r_[qa, va], "position_command": qa + 0.01,
          "torque_command": rng.normal(size=7), "stiffness": np.full(7, 100.0),
          "damping": np.full(7, 0.7), "contact_torque": rng.normal(size=7),
          "process_force_W": v3(), "process_torque_W": v3()},
         {"state": np.r_[qb, vb], "position_command": qb - 0.01, "torque_command": np.zeros(7),
          "stiffness": np.full(7, 10.0), "damping": np.full(7, 0.3),
          "contact_torque": rng.normal(size=7), "process_force_W": v3(),
          "process_torque_W": v3()}),
        (SafetySupervisor(s, model), _SupervisorInputs(qa, va, 30.0),
         _SupervisorInputs(qb, vb, 200.0)),
        (TrajectoryGenerator(path, 500.0, hold_input=True), {"hold": [0.0]}, {"hold": [1.0]}),
    ]
    assert all(dut.num_input_ports() for dut, _, _ in blocks) and dyn_size == 31
    return blocks


def _SupervisorInputs(q, v, F):
    return {"joint_position_measured": q, "joint_velocity_estimated": v,
            "ft_wrench_S": np.r_[0.0, 0.0, 0.0, 0.0, 0.0, -F], "F_normal": [F],
            "F_filtered": [F], "F_cmd": [80.0], "F_d": [80.0], "D_wall": [0.0],
            "t_impact": [0.0], "t_contact": [0.0], "approach_stop": [0.0],
            "position_command": q, "torque_command": np.full(7, 1.0),
            "stiffness": np.full(7, 10.0), "damping": np.full(7, 0.7)}


# Blocks whose outputs are all their state (the same defaults in two fresh contexts).
STATE_OUTPUTS_ONLY = ("TrajectoryGenerator", "SafetySupervisor")


def test_every_block_gives_independent_answers_in_two_contexts(rng):
    s = quiet_scenario(name="Short")
    model = ArmModel(s)
    for dut, inputs_a, inputs_b in _Blocks(s, model, rng):
        name = type(dut).__name__
        a, b = dut.CreateDefaultContext(), dut.CreateDefaultContext()
        for context, inputs, t in ((a, inputs_a, 1.234), (b, inputs_b, 2.5)):
            context.SetTime(t)
            _Fix(dut, context, inputs)
        # Interleaved: A, B, A again (B's evaluation must not move A's answer).
        y_a, y_b = _Eval(dut, a), _Eval(dut, b)
        fresh = dut.CreateDefaultContext()
        fresh.SetTime(1.234)
        _Fix(dut, fresh, inputs_a)
        for got, want in zip(_Eval(dut, a), _Eval(dut, fresh), strict=True):
            np.testing.assert_array_equal(got, want, err_msg=name)
        for got, want in zip(y_a, _Eval(dut, fresh), strict=True):
            np.testing.assert_array_equal(got, want, err_msg=name)
        if name not in STATE_OUTPUTS_ONLY:  # the two contexts' answers differ
            assert any(not np.array_equal(x, y) for x, y in zip(y_a, y_b, strict=True)), name
        if dut.GetUniquePeriodicDiscreteUpdateAttribute() is not None:  # its updates too
            update = dut.EvalUniquePeriodicDiscreteUpdate
            values = lambda u: [u.get_vector(i).CopyToVector()  # noqa: E731
                                for i in range(u.num_groups())]
            u_a, u_b = values(update(a)), values(update(b))
            for got, want in zip(u_a, values(update(fresh)), strict=True):
                np.testing.assert_array_equal(got, want, err_msg=name)
            assert any(not np.array_equal(x, y) for x, y in zip(u_a, u_b, strict=True)), name


def test_a_blocks_plant_context_belongs_to_its_context():
    s = quiet_scenario(name="Short")
    model = ArmModel(s)
    dut = DirectKinematics(model)
    a, b = dut.CreateDefaultContext(), dut.CreateDefaultContext()
    pa, pb = dut.plant_context(a), dut.plant_context(b)
    assert pa is not pb and dut.plant_context(a) is pa  # its own, and kept
    clone = a.Clone()
    assert dut.plant_context(clone) is not pa  # a cloned Context gets its own copy
    q = contact_pose(s)
    dut.get_input_port(0).FixValue(a, q)
    dut.get_input_port(1).FixValue(a, np.zeros(7))
    dut.get_output_port().Eval(a)
    np.testing.assert_array_equal(model.plant.GetPositions(pa), q)
    np.testing.assert_array_equal(model.plant.GetPositions(pb),
                                  model.plant.GetPositions(model.plant.CreateDefaultContext()))


def test_one_arm_model_per_controller(monkeypatch):
    import grinding.model.arm_model as arm_model

    built = []
    original = arm_model.ArmModel.__init__

    def counting(self, scenario):
        built.append(1)
        original(self, scenario)

    monkeypatch.setattr(arm_model.ArmModel, "__init__", counting)
    s = quiet_scenario(name="Short")
    for controller in CALLBACKS:
        built.clear()
        MakeController(s, controller=controller)
        assert len(built) == 1, controller


def _Noise(seed, t=0.05):
    """The F/T and distance noise of a closed loop seeded by InitializeContext."""
    s = quiet_scenario(f"seed={seed}", "ft_sensor.force_noise_std_N=2.0",
                       "control.distance_noise_std_m=0.001", name="Short")
    loop = BuildClosedLoop(s)
    simulator = Simulator(loop.diagram)
    context = simulator.get_mutable_context()
    InitializeContext(loop.diagram, context, s)  # the one call after building
    simulator.Initialize()
    samples = []
    for k in range(1, 6):
        simulator.AdvanceTo(k * t / 5)
        samples.append(np.concatenate([
            loop.station.GetOutputPort("ft_wrench_S").Eval(
                loop.station.GetMyContextFromRoot(context)),
            loop.controller.GetOutputPort("D_wall").Eval(
                loop.controller.GetMyContextFromRoot(context))]))
    return np.array(samples)


def test_one_seed_sets_every_random_source():
    a, b, c = _Noise(7), _Noise(7), _Noise(8)
    np.testing.assert_array_equal(a, b)  # repeatable
    assert np.all(a[:, 5] != c[:, 5])  # the F/T noise follows the seed
    assert np.all(a[:, 6] != c[:, 6])  # and so does the distance's
