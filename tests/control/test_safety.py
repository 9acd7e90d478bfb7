"""The safety supervisor (grinding.control.safety): its pure step, its commands, its system.

The closed-loop reactions to injected faults are in tests/cell/test_faults.py.
"""

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from conftest import quiet_scenario
from grinding.cell.kuka_driver import JointImpedanceTorque
from grinding.config import LoadScenario, ScenarioError
from grinding.control.joint_safety import HoldImpedance, SoftJointLimits
from grinding.control.opspace import POSITIONING_JOINTS
from grinding.control.safety import (
    ALWAYS,
    FAULTS,
    REASON_MODE,
    Fault,
    HoldTorque,
    InitialState,
    Median3,
    Mode,
    Reason,
    ReasonName,
    RetractSetpoint,
    SafeCommands,
    SafetyLimits,
    SafetySupervisor,
    StateFields,
    SupervisorInputs,
    SupervisorStep,
    TripMode,
    WithFields,
)
from grinding.control.transition import TransitionSelector
from grinding.evaluation.metrics import SafetyMetrics
from grinding.model.cell_model import MakeArmModel, WallFacePose
from grinding.model.kinematics import StartPose


def replace(obj, **changes):
    """A copy with fields changed: of the inputs (a NamedTuple), the limits, or a state."""
    if isinstance(obj, SupervisorInputs):
        return obj._replace(**changes)
    if dataclasses.is_dataclass(obj):
        return dataclasses.replace(obj, **changes)
    return WithFields(obj, **changes)


def f(x) -> SimpleNamespace:
    """The state's fields by name."""
    return SimpleNamespace(**StateFields(x))

PERIOD = 0.002
K_HOLD = np.array([1000.0, 1000.0, 1000.0, 1000.0, 300.0, 100.0, 100.0])
D_HOLD = np.full(7, 0.7)


@pytest.fixture(scope="module")
def scenario():
    return quiet_scenario(name="Short")


@pytest.fixture(scope="module")
def limits(scenario):
    return SafetyLimits.FromScenario(scenario)


def _grinding_inputs(scenario, t=5.0, **changes) -> SupervisorInputs:
    """Inputs of a tick in the middle of grinding: latched at 2 s, 80 N, all finite."""
    q = StartPose(scenario)
    u = SupervisorInputs(
        t=t, q=q, v=np.zeros(7), wrench=np.array([0.0, 0.0, 0.0, 0.0, 0.0, -80.0 + t]),
        F_normal=80.0, F_filtered=80.0, F_cmd=80.0, F_d=80.0, D_wall=-0.0003,
        t_impact=2.0, t_contact=2.1, approach_stop=None, q_cmd=q + 0.01,
        tau_cmd=np.full(7, 1.0), k_cmd=np.array([0, 0, 2000, 0, 10, 10, 10.0]),
        d_cmd=np.array([0, 0, 0.7, 0, 1, 1, 1.0]))
    return replace(u, **changes)


def _settled(scenario, limits, u=None) -> list:
    """The state after three nominal ticks (force history full)."""
    x = InitialState(np.zeros(7))
    for k in range(3):
        x = SupervisorStep(x, replace(u or _grinding_inputs(scenario), t=4.994 + PERIOD * k),
                           limits)
    assert Mode(int(f(x).mode)) == Mode.RUN
    return x


# ---------------------------------------------------------------------------
# The pure step, one reason at a time.


def _nan_at(array, i=0):
    a = np.array(array, float)
    a[i] = np.nan
    return a


HARD_CASES = [
    ("q NaN", lambda u: replace(u, q=_nan_at(u.q)), Reason.NON_FINITE, Mode.HOLD),
    ("v inf", lambda u: replace(u, v=np.full(7, np.inf)), Reason.NON_FINITE, Mode.HOLD),
    ("wrench NaN", lambda u: replace(u, wrench=_nan_at(u.wrench, 5)), Reason.NON_FINITE,
     Mode.HOLD),
    ("tau command NaN", lambda u: replace(u, tau_cmd=_nan_at(u.tau_cmd, 1)),
     Reason.NON_FINITE, Mode.HOLD),
    ("stiffness NaN", lambda u: replace(u, k_cmd=_nan_at(u.k_cmd, 4)), Reason.NON_FINITE,
     Mode.HOLD),
    ("joint 2 at its limit", lambda u: replace(u, q=np.where(np.arange(7) == 1,
                                                             math.radians(119.5), u.q)),
     Reason.JOINT_POSITION, Mode.HOLD),
    ("joint 1 too fast", lambda u: replace(u, v=np.where(np.arange(7) == 0, 1.9, 0.0)),
     Reason.JOINT_VELOCITY, Mode.HOLD),
    ("joint 6 torque at its limit", lambda u: replace(u, tau_cmd=np.where(
        np.arange(7) == 5, -38.0, 0.0)), Reason.JOINT_TORQUE, Mode.HOLD),
]


@pytest.mark.parametrize("name, change, reason, mode", HARD_CASES, ids=[c[0] for c in HARD_CASES])
def test_hard_faults_trip_on_the_tick_they_appear(scenario, limits, name, change, reason, mode):
    x = _settled(scenario, limits)
    u = change(_grinding_inputs(scenario, t=5.0))
    y = SupervisorStep(x, u, limits)
    assert Reason(int(f(y).reason)) == reason and Mode(int(f(y).mode)) == mode
    assert f(y).trip_time == 5.0 and f(y).trips == 1 and Reason(int(f(y).first_reason)) == reason
    assert f(y).hold_path == 1.0
    # The hold's setpoint is the last valid measured position.
    np.testing.assert_array_equal(f(y).q_target, StartPose(scenario)
                                  if reason != Reason.JOINT_POSITION else u.q)


def test_joint_limits_are_the_models_less_the_margin(scenario, limits):
    plant, h = MakeArmModel(scenario, with_tool=False)
    upper = plant.GetJointByName("lwr_joint_2", h.arm).position_upper_limits()[0]
    margin = math.radians(scenario.safety.joint_limit_margin_deg)
    assert limits.q_upper_rad[1] == pytest.approx(upper - margin)
    q = StartPose(scenario)
    x = _settled(scenario, limits)
    inside = _grinding_inputs(scenario, q=np.where(np.arange(7) == 1, upper - 1.1 * margin, q))
    assert Mode(int(f(SupervisorStep(x, inside, limits)).mode)) == Mode.RUN


def test_a_single_spike_never_trips_two_samples_above_F_max_do(scenario, limits):
    x = _settled(scenario, limits)
    F_max = limits.F_max_N
    assert F_max == pytest.approx(1.5 * scenario.task.force_N)
    for k, F in enumerate((580.0, 80.0, -420.0, 80.0)):  # isolated outliers
        x = SupervisorStep(x, _grinding_inputs(scenario, t=5.0 + k * PERIOD, F_normal=F), limits)
        assert Mode(int(f(x).mode)) == Mode.RUN
    x = SupervisorStep(x, _grinding_inputs(scenario, t=5.01, F_normal=F_max + 1), limits)
    assert Mode(int(f(x).mode)) == Mode.RUN  # one sample: not yet
    x = SupervisorStep(x, _grinding_inputs(scenario, t=5.012, F_normal=F_max + 1), limits)
    assert Mode(int(f(x).mode)) == Mode.RETRACT and Reason(int(f(x).reason)) == Reason.OVERFORCE
    assert f(x).trip_time == pytest.approx(5.012)


def test_force_error_band_only_while_grinding(scenario, limits):
    F = scenario.task.force_N + limits.force_error_N + 1.0  # above the band, below F_max
    assert F < limits.F_max_N
    x = _settled(scenario, limits)
    for k in range(2):
        x = SupervisorStep(x, _grinding_inputs(scenario, t=5.0 + k * PERIOD, F_normal=F), limits)
    assert Reason(int(f(x).reason)) == Reason.FORCE_ERROR and Mode(int(f(x).mode)) == Mode.RETRACT
    # During the force ramp (t < t_impact + w) the band does not apply.
    ramp = dict(t_impact=4.9, F_d=10.0)
    x = _settled(scenario, limits, _grinding_inputs(scenario, **ramp))
    for k in range(3):
        x = SupervisorStep(x, _grinding_inputs(scenario, t=5.0 + k * PERIOD, F_normal=F, **ramp),
                           limits)
    assert Mode(int(f(x).mode)) == Mode.RUN


def test_the_force_bands_stay_outside_the_raw_force_noise():
    """At 30 N under 3x the F/T noise (std 6 N) the ratios' bands lie inside the noise.

    force_error_ratio x 30 N = 9 N (1.5 sigma) and F_max = 45 N would be
    crossed by the median of 3 raw ticks of noise alone every few hundred
    ticks; both widen to the raw force's noise band (4 sigma, 24 N), which
    200000 ticks of the same noise never cross. On the paper's 80 N and 2 N
    noise the ratios rule, unchanged.
    """
    s = LoadScenario(name="Paper", overrides=["task.force_N=30",
                                              "ft_sensor.force_noise_std_N=6.0"])
    lim = SafetyLimits.FromScenario(s)
    assert lim.force_error_N == pytest.approx(24.0) and lim.F_max_N == pytest.approx(54.0)
    paper = SafetyLimits.FromScenario(LoadScenario(name="Paper"))
    assert paper.force_error_N == pytest.approx(24.0) and paper.F_max_N == pytest.approx(120.0)
    F = 30.0 + np.random.default_rng(3).normal(scale=6.0, size=200_000)
    median = np.median(np.lib.stride_tricks.sliding_window_view(F, 3), axis=1)
    assert (median > 30.0 + lim.force_error_N).sum() == 0 and (median > lim.F_max_N).sum() == 0
    assert (median > 30.0 + 0.3 * 30.0).sum() > 500  # the ratio's band alone: noise trips it
    assert (median > 1.5 * 30.0).sum() > 0


def test_contact_loss_needs_its_time_then_reapproaches(scenario, limits):
    x = _settled(scenario, limits)
    low = 0.5 * limits.F_contact_loss_N
    n = int(round(limits.contact_loss_time_s / PERIOD))
    t = 5.0
    for _ in range(n + 3):  # the median needs 2 low samples; then the window
        x = SupervisorStep(x, _grinding_inputs(scenario, t=t, F_normal=low), limits)
        if Mode(int(f(x).mode)) != Mode.RUN:
            break
        t += PERIOD
    assert Reason(int(f(x).reason)) == Reason.CONTACT_LOST
    assert Mode(int(f(x).mode)) == Mode.REAPPROACH
    assert t - 5.0 == pytest.approx(limits.contact_loss_time_s + PERIOD, abs=1e-9)
    assert f(x).hold_path == 1.0 and f(x).reset == 1.0  # the old latch must open
    # The same low force before the ramp is over is no contact loss (touch-down).
    early = _settled(scenario, limits, _grinding_inputs(scenario, t_impact=4.5))
    for k in range(n + 5):
        early = SupervisorStep(early, _grinding_inputs(
            scenario, t=5.0 + k * PERIOD, t_impact=4.5, F_normal=low), limits)
    assert Mode(int(f(early).mode)) == Mode.RUN


def test_reapproach_resets_the_latch_once_then_waits_for_contact(scenario, limits):
    x = replace(_settled(scenario, limits), mode=float(Mode.REAPPROACH),
                reason=float(Reason.CONTACT_LOST), trip_time=5.0, trips=1.0, flushed=0.0,
                first_reason=float(Reason.CONTACT_LOST), first_trip_time=5.0)
    # The old latch (t_impact < trip) and the old contact's filtered force: reset.
    x = SupervisorStep(x, _grinding_inputs(scenario, t=5.002, F_normal=0.0, F_filtered=40.0),
                       limits)
    assert f(x).reset == 1.0 and Mode(int(f(x).mode)) == Mode.REAPPROACH
    # Unlatched, the filter forgets: released.
    x = SupervisorStep(x, _grinding_inputs(scenario, t=5.1, F_normal=0.0, F_filtered=0.5,
                                           t_impact=math.inf, t_contact=math.inf), limits)
    assert f(x).reset == 0.0 and f(x).flushed == 1.0
    # Relatched, a light new touch (filtered force above the threshold) does not reset again.
    touch = dict(t_impact=5.2, t_contact=5.3, F_normal=3.0, F_filtered=2.0)
    x = SupervisorStep(x, _grinding_inputs(scenario, t=5.4, **touch), limits)
    assert f(x).reset == 0.0 and Mode(int(f(x).mode)) == Mode.REAPPROACH
    # The new ramp over, but no real contact force yet (the F/T feels the
    # tool's own acceleration too): still re-approaching.
    t = 5.2 + limits.ramp_time_s
    x = SupervisorStep(x, _grinding_inputs(scenario, t=t, **touch), limits)
    assert Mode(int(f(x).mode)) == Mode.REAPPROACH
    # Back to run once the force is real (2 of the last 3 ticks).
    pressed = {**touch, "F_normal": 80.0}
    x = SupervisorStep(x, _grinding_inputs(scenario, t=t + PERIOD, **pressed), limits)
    assert Mode(int(f(x).mode)) == Mode.REAPPROACH
    x = SupervisorStep(x, _grinding_inputs(scenario, t=t + 2 * PERIOD, **pressed), limits)
    assert Mode(int(f(x).mode)) == Mode.RUN and f(x).hold_path == 0.0
    assert Reason(int(f(x).first_reason)) == Reason.CONTACT_LOST  # the record stays


def test_no_wall_during_the_reapproach_holds(scenario, limits):
    x = replace(_settled(scenario, limits), mode=float(Mode.REAPPROACH),
                reason=float(Reason.CONTACT_LOST), trip_time=5.0, trips=1.0, flushed=1.0,
                first_reason=float(Reason.CONTACT_LOST), first_trip_time=5.0,
                F_hist=np.zeros(3))  # the contact has been lost for a while
    deep = -1.5 * limits.max_penetration_m
    y = SupervisorStep(x, _grinding_inputs(scenario, t=6.0, F_normal=0.0, F_filtered=0.0,
                                           t_impact=5.2, t_contact=math.inf, D_wall=deep),
                       limits)
    assert Reason(int(f(y).reason)) == Reason.NO_WALL and Mode(int(f(y).mode)) == Mode.HOLD
    assert f(y).trips == 2 and Reason(int(f(y).first_reason)) == Reason.CONTACT_LOST
    # A contact "felt" (t_contact) by a light force, the arm's push on the tool: no wall still.
    light = dict(t=6.0, F_normal=12.0, F_filtered=10.0, t_impact=5.2, t_contact=5.5, D_wall=deep)
    x3 = x
    for k in range(3):
        x3 = SupervisorStep(x3, _grinding_inputs(scenario, **{**light, "t": 6.0 + k * PERIOD}),
                            limits)
    assert Reason(int(f(x3).reason)) == Reason.NO_WALL
    # The disc pressed on the hole's bottom (a real force): not a missing wall.
    pressed = {**light, "F_normal": 60.0}
    x4 = replace(x, F_hist=np.full(3, 60.0))
    x4 = SupervisorStep(x4, _grinding_inputs(scenario, **pressed), limits)
    assert Mode(int(f(x4).mode)) == Mode.REAPPROACH


def test_distance_invalid_before_contact_stops_the_approach_until_valid(scenario, limits):
    approach = dict(t_impact=math.inf, t_contact=math.inf, F_normal=0.0, F_filtered=0.0,
                    F_d=0.0, D_wall=0.03)
    x = _settled(scenario, limits, _grinding_inputs(scenario, **approach))
    # Camera: its stop_approach decides; without a camera, a non-finite D_wall.
    for change in (dict(approach_stop=True), dict(D_wall=math.nan)):
        y = SupervisorStep(x, _grinding_inputs(scenario, t=5.0, **{**approach, **change}),
                           limits)
        assert Mode(int(f(y).mode)) == Mode.STOP_APPROACH and f(y).hold_path == 1.0
        assert Reason(int(f(y).reason)) == Reason.DISTANCE_INVALID
        z = SupervisorStep(y, _grinding_inputs(scenario, t=5.1, **approach,
                                               approach_stop=False), limits)
        assert Mode(int(f(z).mode)) == Mode.RUN and f(z).hold_path == 0.0
    # After the contact the camera is not needed.
    y = SupervisorStep(_settled(scenario, limits), _grinding_inputs(scenario, D_wall=math.nan),
                       limits)
    assert Mode(int(f(y).mode)) == Mode.RUN


def test_frozen_ft_in_contact_retracts(scenario, limits):
    x = _settled(scenario, limits)
    frozen = np.array([0.1, 0.2, 0.0, 1.0, 2.0, -80.0])
    n = int(round(limits.ft_stale_time_s / PERIOD))
    for k in range(n + 1):
        x = SupervisorStep(x, _grinding_inputs(scenario, t=5.0 + k * PERIOD, wrench=frozen),
                           limits)
        if k < n:
            assert Mode(int(f(x).mode)) == Mode.RUN, k
    assert Reason(int(f(x).reason)) == Reason.FT_STALE and Mode(int(f(x).mode)) == Mode.RETRACT
    # In free space a constant reading (a noise-free simulation at rest) is fine.
    free = dict(t_impact=math.inf, t_contact=math.inf, F_normal=0.0, F_filtered=0.0)
    y = _settled(scenario, limits, _grinding_inputs(scenario, **free, wrench=frozen))
    for k in range(2 * n):
        y = SupervisorStep(y, _grinding_inputs(scenario, t=5.0 + k * PERIOD, wrench=frozen,
                                               **free), limits)
    assert Mode(int(f(y).mode)) == Mode.RUN


def test_measured_force_off_the_command_retracts_after_its_time(scenario, limits):
    x = _settled(scenario, limits)
    off = dict(F_filtered=80.0 - limits.ft_mismatch_N - 5.0)
    n = int(round(limits.ft_mismatch_time_s / PERIOD))
    for k in range(n + 1):
        x = SupervisorStep(x, _grinding_inputs(scenario, t=5.0 + k * PERIOD, **off), limits)
        if k < n:
            assert Mode(int(f(x).mode)) == Mode.RUN, k
    assert Reason(int(f(x).reason)) == Reason.FT_MISMATCH and Mode(int(f(x).mode)) == Mode.RETRACT


def test_latched_modes_stay_and_only_escalate_on_measurements(scenario, limits):
    x = _settled(scenario, limits)
    x = SupervisorStep(x, _grinding_inputs(scenario, t=5.0, F_normal=500.0), limits)
    x = SupervisorStep(x, _grinding_inputs(scenario, t=5.002, F_normal=500.0), limits)
    assert Mode(int(f(x).mode)) == Mode.RETRACT
    # The laws' raw commands are not sent while retracting: their saturation is no fault.
    y = SupervisorStep(x, _grinding_inputs(scenario, t=5.004, tau_cmd=np.full(7, 1e3)), limits)
    assert Mode(int(f(y).mode)) == Mode.RETRACT and f(y).trips == 1
    y = SupervisorStep(y, _grinding_inputs(scenario, t=5.006, F_normal=80.0), limits)
    assert Mode(int(f(y).mode)) == Mode.RETRACT  # latched, even with a good force again
    # A measurement gone bad escalates to the hold.
    z = SupervisorStep(y, _grinding_inputs(scenario, t=5.008, q=np.full(7, np.nan)), limits)
    assert Mode(int(f(z).mode)) == Mode.HOLD and f(z).trips == 2
    assert Reason(int(f(z).first_reason)) == Reason.OVERFORCE
    w = SupervisorStep(z, _grinding_inputs(scenario, t=5.01), limits)
    assert Mode(int(f(w).mode)) == Mode.HOLD and f(w).trips == 2


def test_monitor_only_records(scenario, limits):
    monitor = replace(limits, act=False)
    x = _settled(scenario, monitor)
    u = _grinding_inputs(scenario, t=5.0, F_normal=500.0)
    x = SupervisorStep(x, u, monitor)
    x = SupervisorStep(x, replace(u, t=5.002), monitor)
    assert Mode(int(f(x).mode)) == Mode.RETRACT and f(x).trips == 1
    assert f(x).hold_path == 0.0 and f(x).reset == 0.0
    q, tau, k, d = SafeCommands(x, u, K_HOLD, D_HOLD, act=False)
    np.testing.assert_array_equal(q, u.q_cmd)
    np.testing.assert_array_equal(tau, u.tau_cmd)
    # Not even a monitor sends a NaN.
    q, tau, k, d = SafeCommands(x, replace(u, tau_cmd=_nan_at(u.tau_cmd)), K_HOLD, D_HOLD,
                                act=False)
    assert np.all(np.isfinite(np.concatenate([q, tau, k, d])))


def test_state_fields_round_trip(scenario, limits):
    x = SupervisorStep(_settled(scenario, limits), _grinding_inputs(scenario), limits)
    fields = StateFields(x)
    assert WithFields(InitialState(np.zeros(7)), **fields) == x
    assert fields["mode"] == Mode.RUN and len(fields["q_valid"]) == 7
    assert Median3([1.0, 500.0, 3.0]) == 3.0
    assert ReasonName(Reason.OVERFORCE) == "overforce" and ReasonName(0) is None
    assert ReasonName(99) is None


# ---------------------------------------------------------------------------
# The commands sent.


def test_safe_commands_per_mode(scenario, limits):
    u = _grinding_inputs(scenario)
    x = _settled(scenario, limits)
    raw = SafeCommands(x, u, K_HOLD, D_HOLD)
    for got, want in zip(raw, (u.q_cmd, u.tau_cmd, u.k_cmd, u.d_cmd), strict=True):
        np.testing.assert_array_equal(got, want)  # run: bit for bit
    for mode in (Mode.STOP_APPROACH, Mode.REAPPROACH):
        np.testing.assert_array_equal(
            SafeCommands(replace(x, mode=float(mode)), u, K_HOLD, D_HOLD)[1], u.tau_cmd)
    target = u.q + 0.05
    for mode in (Mode.RETRACT, Mode.HOLD):
        q, tau, k, d = SafeCommands(replace(x, mode=float(mode), q_target=target), u, K_HOLD,
                                    D_HOLD)
        np.testing.assert_array_equal(q, target)
        np.testing.assert_array_equal(tau, np.zeros(7))
        np.testing.assert_array_equal(k, K_HOLD)
        np.testing.assert_array_equal(d, D_HOLD)
    # The LCM interface's hold: the commanded impedance, the hold's torques.
    torque = np.arange(7.0)
    q, tau, k, d = SafeCommands(replace(x, mode=float(Mode.HOLD), q_target=target), u, K_HOLD,
                                D_HOLD, hold_torque=torque)
    np.testing.assert_array_equal(tau, torque)
    np.testing.assert_array_equal(k, u.k_cmd)


def test_hold_torque_is_the_hold_impedance_on_the_torque_controlled_joints(scenario, rng):
    # Independent: KUKA's joint-impedance law with the hold impedance, against
    # the law with the commanded one (k = 0 on joints 1, 2, 4) plus HoldTorque.
    q, v = rng.normal(size=7), rng.normal(size=7)
    q_t, M = q + rng.normal(scale=0.1, size=7), rng.uniform(0.1, 2.0, size=7)
    k_cmd = np.array([0.0, 0.0, 2000.0, 0.0, 10.0, 10.0, 10.0])
    d_cmd = np.array([0.0, 0.0, 0.7, 0.0, 1.0, 1.0, 1.0])
    zero = np.zeros(7)
    tau = HoldTorque(q_t, q, v, k_cmd, K_HOLD, D_HOLD, M)
    with_hold = JointImpedanceTorque(q, v, q_t, tau, k_cmd, d_cmd, M, zero)
    hold = JointImpedanceTorque(q, v, q_t, zero, K_HOLD, D_HOLD, M, zero)
    idx = list(POSITIONING_JOINTS)
    np.testing.assert_allclose(with_hold[idx], hold[idx], rtol=1e-12, atol=1e-12)
    assert tau[2] == 0.0  # E1 is already stiffer than the hold


def test_retract_setpoint_moves_the_wrist_centre_back_along_the_normal(scenario):
    plant, h = MakeArmModel(scenario)
    context = plant.CreateDefaultContext()
    world = plant.world_frame()
    q = StartPose(scenario)
    n_W = WallFacePose(scenario.wall).rotation().matrix()[:, 2]

    def wrist(q):
        plant.SetPositions(context, q)
        return plant.CalcRelativeTransform(context, world, h.wrist_frame).translation()

    # The Jacobian by central differences of the forward kinematics (independent).
    J = np.column_stack([(wrist(q + 1e-6 * e) - wrist(q - 1e-6 * e)) / 2e-6
                         for e in np.eye(7)[list(POSITIONING_JOINTS)]])
    d = 0.002
    q_r = RetractSetpoint(q, J, n_W, d)
    np.testing.assert_allclose(wrist(q_r) - wrist(q), d * n_W, atol=2e-5)
    np.testing.assert_array_equal(q_r[[2, 4, 5, 6]], q[[2, 4, 5, 6]])


# ---------------------------------------------------------------------------
# The system.


def _supervisor(scenario):
    dut = SafetySupervisor(scenario)
    context = dut.CreateDefaultContext()
    u = _grinding_inputs(scenario, t=0.0)
    fixed = {"joint_position_measured": u.q, "joint_velocity_estimated": u.v,
             "ft_wrench_S": u.wrench, "F_normal": [80.0], "F_filtered": [80.0],
             "F_cmd": [80.0], "F_d": [80.0], "D_wall": [0.0], "t_impact": [-2.0],
             "t_contact": [-1.9], "position_command": u.q_cmd, "torque_command": u.tau_cmd,
             "stiffness": u.k_cmd, "damping": u.d_cmd}
    for name, value in fixed.items():
        dut.GetInputPort(name).FixValue(context, np.asarray(value, float))
    return dut, context, u


def _out(dut, context, name):
    return dut.GetOutputPort(name).Eval(context)


def test_supervisor_passes_the_commands_through_on_the_ticks(scenario):
    dut, context, u = _supervisor(scenario)
    simulator = Simulator(dut, context)
    simulator.Initialize()
    for name, value in (("joint_position_command", u.q_cmd),
                        ("joint_torque_command", u.tau_cmd), ("joint_stiffness", u.k_cmd),
                        ("joint_damping", u.d_cmd)):
        np.testing.assert_array_equal(_out(dut, context, name), value)
    # Sampled and held: a new raw command shows after the next tick only.
    simulator.AdvanceTo(0.001)  # the tick at 0 is done
    dut.GetInputPort("torque_command").FixValue(context, np.full(7, 2.0))
    simulator.AdvanceTo(0.0019)
    np.testing.assert_array_equal(_out(dut, context, "joint_torque_command"), u.tau_cmd)
    simulator.AdvanceTo(0.0021)
    np.testing.assert_array_equal(_out(dut, context, "joint_torque_command"), np.full(7, 2.0))
    status = _out(dut, context, "safety_status")
    assert status[0] == Mode.RUN and status[3] == 0
    assert _out(dut, context, "hold_path")[0] == 0.0
    assert _out(dut, context, "reset_transition")[0] == 0.0


def test_supervisor_holds_within_the_tick_a_nan_appears(scenario):
    dut, context, u = _supervisor(scenario)
    simulator = Simulator(dut, context)
    simulator.Initialize()
    simulator.AdvanceTo(0.011)  # ticks up to 0.010 done
    q_valid = u.q.copy()
    dut.GetInputPort("joint_position_measured").FixValue(context, np.full(7, np.nan))
    # The NaN is there from 0.011 s on; the tick at 0.012 s sees it and its
    # commands hold from then on: no control period passes with the raw ones.
    simulator.AdvanceTo(0.0121)
    status = _out(dut, context, "safety_status")
    assert Mode(int(status[0])) == Mode.HOLD and Reason(int(status[1])) == Reason.NON_FINITE
    assert status[2] == pytest.approx(0.012)
    fields = StateFields(dut.state(context))  # the whole state, as the status says
    assert fields["mode"] == Mode.HOLD and fields["q_valid"] == pytest.approx(list(u.q))
    np.testing.assert_array_equal(_out(dut, context, "joint_position_command"), q_valid)
    np.testing.assert_array_equal(_out(dut, context, "joint_torque_command"), np.zeros(7))
    h = scenario.hardware
    np.testing.assert_array_equal(_out(dut, context, "joint_stiffness"),
                                  h.hold_stiffness_Nm_per_rad)
    np.testing.assert_array_equal(_out(dut, context, "joint_damping"),
                                  np.full(7, h.hold_damping))
    assert _out(dut, context, "hold_path")[0] == 1.0


def test_supervisor_retracts_along_the_wall_normal(scenario):
    dut, context, u = _supervisor(scenario)
    simulator = Simulator(dut, context)
    simulator.Initialize()
    simulator.AdvanceTo(0.005)
    dut.GetInputPort("F_normal").FixValue(context, [500.0])
    simulator.AdvanceTo(0.0081)  # ticks at 0.006 and 0.008: 2 of 3 above F_max
    status = _out(dut, context, "safety_status")
    assert Mode(int(status[0])) == Mode.RETRACT and status[2] == pytest.approx(0.008)
    q_cmd = _out(dut, context, "joint_position_command")
    np.testing.assert_array_equal(_out(dut, context, "joint_torque_command"), np.zeros(7))
    plant, h = MakeArmModel(scenario)
    pc = plant.CreateDefaultContext()
    world = plant.world_frame()

    def wrist(q):
        plant.SetPositions(pc, q)
        return plant.CalcRelativeTransform(pc, world, h.wrist_frame).translation()

    n_W = WallFacePose(scenario.wall).rotation().matrix()[:, 2]
    moved = wrist(q_cmd) - wrist(u.q)
    d = scenario.safety.retract_distance_m
    assert moved @ n_W == pytest.approx(d, rel=0.05)  # back from the wall, first order
    assert np.linalg.norm(moved - (moved @ n_W) * n_W) < 0.1 * d


def test_supervisor_trips_the_camera_stop_on_its_tick(scenario):
    dut, context, _ = _supervisor(scenario)
    dut.GetInputPort("t_impact").FixValue(context, [math.inf])
    dut.GetInputPort("t_contact").FixValue(context, [math.inf])
    dut.GetInputPort("approach_stop").FixValue(context, [0.0])
    simulator = Simulator(dut, context)
    simulator.Initialize()
    simulator.AdvanceTo(0.0031)
    assert _out(dut, context, "hold_path")[0] == 0.0
    dut.GetInputPort("approach_stop").FixValue(context, [1.0])
    simulator.AdvanceTo(0.0041)  # the tick at 0.004 saw it
    assert _out(dut, context, "hold_path")[0] == 1.0
    assert Mode(int(_out(dut, context, "safety_status")[0])) == Mode.STOP_APPROACH
    # (The controller adds the camera's stop to hold_path in C++, so that it reaches the
    # path before the supervisor's tick: test_camera_distance.py.)


def test_supervisor_on_the_lcm_interface_keeps_the_bridges_impedance(scenario):
    dut = SafetySupervisor(scenario, hold_impedance=False)
    context = dut.CreateDefaultContext()
    _, _, u = _supervisor(scenario)
    for name, value in (("joint_position_measured", u.q), ("joint_velocity_estimated", u.v),
                        ("ft_wrench_S", u.wrench), ("F_normal", [80.0]), ("F_filtered", [80.0]),
                        ("F_cmd", [80.0]), ("F_d", [80.0]), ("D_wall", [0.0]),
                        ("t_impact", [-2.0]), ("t_contact", [-1.9]),
                        ("position_command", u.q_cmd), ("torque_command", u.tau_cmd),
                        ("stiffness", u.k_cmd), ("damping", u.d_cmd)):
        dut.GetInputPort(name).FixValue(context, np.asarray(value, float))
    simulator = Simulator(dut, context)
    simulator.Initialize()
    dut.GetInputPort("joint_velocity_estimated").FixValue(context, np.full(7, np.nan))
    simulator.AdvanceTo(0.0021)
    assert Mode(int(_out(dut, context, "safety_status")[0])) == Mode.HOLD
    np.testing.assert_array_equal(_out(dut, context, "joint_stiffness"), u.k_cmd)
    # At rest on its setpoint (the velocity's last valid value is 0): no torque, finite.
    np.testing.assert_array_equal(_out(dut, context, "joint_torque_command"), np.zeros(7))


def test_transition_reset_reopens_the_latch():
    dut = TransitionSelector(0.01, 0.0005, 0.05, 1.5, 500.0, reset_input=True)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("D_wall").FixValue(context, [0.0])
    dut.GetInputPort("F_normal").FixValue(context, [80.0])
    dut.GetInputPort("reset").FixValue(context, [0.0])
    simulator = Simulator(dut, context)
    simulator.Initialize()
    assert dut.GetOutputPort("t_impact").Eval(context)[0] == 0.0
    dut.GetInputPort("reset").FixValue(context, [1.0])
    dut.GetInputPort("D_wall").FixValue(context, [0.02])
    simulator.AdvanceTo(0.0101)
    assert math.isinf(dut.GetOutputPort("t_impact").Eval(context)[0])
    assert math.isinf(dut.GetOutputPort("t_contact").Eval(context)[0])
    from grinding.control.transition import ForceSelection

    assert dut.GetOutputPort("S_f").Eval(context)[0] == pytest.approx(
        ForceSelection(0.02, 0.01, 0.0005, 0.05))
    dut.GetInputPort("reset").FixValue(context, [0.0])
    simulator.AdvanceTo(0.0141)  # released: the felt contact latches again at once
    assert dut.GetOutputPort("t_impact").Eval(context)[0] == pytest.approx(0.012)
    # Without the input declared, the selector has its two ports only.
    assert TransitionSelector(0.01, 0.0005, 0.05, 1.5, 500.0).num_input_ports() == 2


def test_safety_metrics_from_a_status_log():
    t = np.arange(6) * PERIOD
    status = np.zeros((6, 6))
    status[:, 2] = np.nan
    status[:, 5] = np.nan
    status[3:] = [Mode.REAPPROACH, Reason.CONTACT_LOST, 0.004, 1, Reason.CONTACT_LOST, 0.004]
    status[5] = [Mode.HOLD, Reason.NO_WALL, 0.008, 2, Reason.CONTACT_LOST, 0.004]
    m = SafetyMetrics({"t": t, "safety_status": status, "tau_cmd": np.zeros((6, 7)),
                       "q_cmd": np.zeros((6, 7))})
    assert m["safety_stop"] == "contact_lost" and m["safety_trip_time_s"] == 0.004
    assert m["safety_trips"] == [
        {"reason": "contact_lost", "mode": "reapproach", "time_s": 0.004},
        {"reason": "no_wall", "mode": "hold", "time_s": 0.008}]
    assert m["safety_mode_final"] == "hold" and m["commands_finite"]
    bad = np.zeros((6, 7))
    bad[2, 3] = np.inf
    quiet = SafetyMetrics({"t": t, "safety_status": np.zeros((6, 6)), "tau_cmd": bad})
    assert quiet["safety_stop"] is None and not quiet["commands_finite"]


@pytest.mark.parametrize("override, field", [
    ("safety.max_force_ratio=0.9", "safety.max_force_ratio"),
    ("safety.contact_loss_ratio=1.2", "safety.contact_loss_ratio"),
    ("safety.retract_distance_m=0", "safety.retract_distance_m"),
    ("safety.contact_loss_time_s=0.001", "safety.contact_loss_time_s"),
    ("safety.torque_limit_fraction=1.5", "safety.torque_limit_fraction"),
    ("safety.ft_stale_time_s=-1", "safety.ft_stale_time_s"),
])
def test_safety_fields_are_validated(override, field):
    with pytest.raises(ScenarioError, match=field.replace(".", r"\.")):
        LoadScenario(overrides=[override])


# ---------------------------------------------------------------------------
# The fault table: a new fault is one row.


def test_the_reasons_and_their_modes_come_from_the_table():
    assert [(f.name, f.code) for f in FAULTS][:5] == [
        ("non_finite", 1), ("joint_position", 2), ("joint_velocity", 3), ("joint_torque", 4),
        ("overforce", 5)]
    # The codes logs keep are stable; the names and modes follow the rows.
    assert (Reason.FORCE_ERROR, Reason.NO_WALL, Reason.NONE) == (11, 10, 0)
    assert REASON_MODE[Reason.CONTACT_LOST] == Mode.REAPPROACH
    assert {ReasonName(f.code) for f in FAULTS} == {f.name for f in FAULTS}
    assert set(REASON_MODE) == set(Reason) - {Reason.NONE}


def test_a_new_fault_is_one_row_of_the_table(scenario, limits):
    hot = Fault("wrist_torque_high", 12, Mode.RETRACT, ALWAYS,
                lambda x, u, lim, commands: commands and abs(u.tau_cmd[5]) > 20.0)
    table = (*FAULTS, hot)
    x = _settled(scenario, limits)
    u = _grinding_inputs(scenario, t=5.0, tau_cmd=np.where(np.arange(7) == 5, 25.0, 1.0))
    assert Mode(int(f(SupervisorStep(x, u, limits)).mode)) == Mode.RUN  # not in the table
    y = SupervisorStep(x, u, limits, faults=table)
    assert f(y).reason == 12 and Mode(int(f(y).mode)) == Mode.RETRACT
    assert f(y).trips == 1 and f(y).first_reason == 12 and f(y).hold_path is True
    assert ReasonName(f(y).reason, table) == "wrist_torque_high"
    np.testing.assert_array_equal(f(y).q_target, StartPose(scenario))  # latched: the hold pose
    # The table's order is the check order: on a tick where it and a non-finite
    # velocity trip, the row listed first wins.
    both = u._replace(v=np.full(7, np.inf))
    assert f(SupervisorStep(x, both, limits, faults=(hot, *FAULTS))).reason == 12
    assert Reason(int(f(SupervisorStep(x, both, limits, faults=table)).reason)) == \
        Reason.NON_FINITE
    # Checked only in the modes it names, and only when its mode is more severe.
    soft = Fault("soft_only", 13, Mode.STOP_APPROACH, (Mode.REAPPROACH,),
                 lambda x, u, lim, commands: True)
    assert Mode(int(f(SupervisorStep(x, u, limits, faults=(soft,))).mode)) == Mode.RUN


def test_without_reapproach_a_reapproaching_fault_holds(scenario, limits):
    holding = replace(limits, reapproach=False)
    assert TripMode(next(f for f in FAULTS if f.name == "contact_lost"), holding) == Mode.HOLD
    assert TripMode(next(f for f in FAULTS if f.name == "contact_lost"), limits) == \
        Mode.REAPPROACH
    assert TripMode(FAULTS[0], holding) == Mode.HOLD


def test_the_supervisor_and_the_bridge_share_the_soft_limits_and_the_hold(scenario, limits):
    from grinding.hardware.fri_bridge import BridgeConfig

    model_limits = MakeArmModelLimits(scenario)
    lower, upper = SoftJointLimits(model_limits, scenario.safety.joint_limit_margin_deg)
    np.testing.assert_array_equal(limits.q_lower_rad, lower)
    np.testing.assert_array_equal(limits.q_upper_rad, upper)
    bridge = BridgeConfig.FromScenario(scenario)
    lower, upper = SoftJointLimits(model_limits, scenario.hardware.joint_limit_margin_deg)
    np.testing.assert_array_equal(bridge.q_lower, lower)
    np.testing.assert_array_equal(bridge.q_upper, upper)
    k, d = HoldImpedance(scenario)
    np.testing.assert_array_equal(bridge.hold_stiffness, k)
    np.testing.assert_array_equal(bridge.hold_damping, d)
    np.testing.assert_array_equal(k, K_HOLD)  # the scenario's figures, independently
    np.testing.assert_array_equal(d, D_HOLD)
    dut = SafetySupervisor(scenario)
    context = dut.CreateDefaultContext()
    np.testing.assert_array_equal(dut.GetOutputPort("joint_stiffness").Eval(context), k)


def MakeArmModelLimits(scenario):
    from grinding.model.cell_model import JointLimits

    plant, h = MakeArmModel(scenario, with_tool=False)
    return JointLimits(plant, h.arm)
