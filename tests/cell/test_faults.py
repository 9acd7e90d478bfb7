"""Fault injection (grinding.cell.faults) and the supervisor's reaction in closed loop.

The closed loops are a fast subset of the fault matrix (``grinding-faults``,
benchmarks/faults.md): Short, from 1 cm in front of the wall (contact latched
at about 1.6 s, grinding from about 2.6 s), faults at 2.8 s, a few seconds
each.
"""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.sensors import ImageRgba8U

from grinding.cell.faults import (
    FAULT_KINDS,
    BumpDepth,
    CheckFaults,
    CommandDelay,
    ControllerScenario,
    DisplacedWallForce,
    DriftBias,
    FaultError,
    HeldSample,
    ImageFault,
    MeasurementFaults,
    ParseFault,
    SpikeAt,
    StationFaultValues,
)
from grinding.config import LoadScenario
from grinding.evaluation.fault_matrix import (
    LongestAbove,
    QuickMatrix,
)
from grinding.evaluation.run import RunScenario
from grinding.model.cell_model import WallFacePose
from grinding.perception.camera_distance import CameraPose_TC, WallOffset

FAULT_AT = 2.8


# ---------------------------------------------------------------------------
# Parsing.


def test_parse_fills_in_the_defaults_and_reads_numbers():
    f = ParseFault("wall_bump:depth_m=0.003, start_s=4")
    assert f.kind == "wall_bump" and f.params["depth_m"] == 0.003 and f.start_s == 4.0
    assert f.params["rise_s"] == FAULT_KINDS["wall_bump"].defaults["rise_s"]
    assert f.end_s == 4.0 + f.params["duration_s"] and f.IsActive(4.0) and not f.IsActive(f.end_s)
    assert ParseFault("command_delay:ticks=3").params["ticks"] == 3
    assert ParseFault("measurement_nan:signal=q").params["signal"] == "q"
    assert math.isinf(ParseFault("camera_offset").end_s)
    assert ParseFault("wall_hole").Describe() == "wall_hole:start_s=9.0,depth_m=0.03"
    assert ParseFault(ParseFault("ft_spikes:period_s=0.05").Describe()) == \
        ParseFault("ft_spikes:period_s=0.05")


@pytest.mark.parametrize("text, message", [
    ("wobble", "unknown fault 'wobble'"),
    ("wall_bump:size=3", "unknown parameter 'size' of wall_bump"),
    ("wall_bump:depth_m", "expected param=value"),
    ("wall_bump:depth_m=deep", "wall_bump.depth_m must be a number"),
    ("wall_bump:depth_m=-0.001", "wall_bump.depth_m must be > 0"),
    ("ft_spikes:start_s=-1", "ft_spikes.start_s must be >= 0"),
    ("ft_drift:rate_N_per_s=nan", "ft_drift.rate_N_per_s must be finite"),
    ("command_delay:ticks=0", "command_delay.ticks must be an integer >= 1"),
    ("command_delay:ticks=1.5", "command_delay.ticks must be an integer >= 1"),
    ("measurement_nan:signal=x", "measurement_nan.signal must be one of q, v, ft"),
    ("camera_offset:offset_m=0.2", "camera_offset.offset_m must be within"),
])
def test_parse_errors_name_the_kind_or_parameter(text, message):
    with pytest.raises(FaultError, match=message) as info:
        ParseFault(text)
    assert len(str(info.value).splitlines()) == 1


def test_check_faults_against_the_run():
    s = LoadScenario(name="Short", overrides=["camera.enabled=false"])
    with pytest.raises(FaultError, match="needs the camera distance"):
        CheckFaults([ParseFault("marker_lost")], s, "geometric")
    with pytest.raises(FaultError, match="given twice"):
        CheckFaults([ParseFault("ft_spikes"), ParseFault("ft_spikes:start_s=1")], s, "geometric")
    with pytest.raises(FaultError, match="start_s must be >= ticks"):
        CheckFaults([ParseFault("command_delay:start_s=0.001,ticks=5")], s, "geometric")
    CheckFaults([ParseFault("marker_lost"), ParseFault("wall_bump")], s, "camera")


# ---------------------------------------------------------------------------
# Profiles and systems.


def test_spikes_alternate_in_sign_and_parity():
    signs = [SpikeAt(k, 100, 10, 140) for k in range(95, 145)]
    hits = [(k, s) for k, s in zip(range(95, 145), signs, strict=True) if s]
    assert hits == [(100, 1.0), (111, -1.0), (120, 1.0), (131, -1.0)]
    # The sample a reader sees: k over (k/rate, (k+1)/rate].
    assert HeldSample(0.0105, 1000.0) == 10 and HeldSample(0.011, 1000.0) == 10
    assert HeldSample(0.0110001, 1000.0) == 11


def test_drift_bump_and_displaced_wall():
    assert DriftBias(0.5, 1.0, 3.0, 10.0) == 0.0
    assert DriftBias(2.0, 1.0, 3.0, 10.0) == pytest.approx(10.0)
    assert DriftBias(9.0, 1.0, 3.0, 10.0) == pytest.approx(20.0)  # kept after the window
    assert BumpDepth(1.0, 1.0, 0.5, 0.002, 0.1) == 0.0
    assert BumpDepth(1.05, 1.0, 0.5, 0.002, 0.1) == pytest.approx(0.001)
    assert BumpDepth(1.3, 1.0, 0.5, 0.002, 0.1) == pytest.approx(0.002)
    assert BumpDepth(1.55, 1.0, 0.5, 0.002, 0.1) == pytest.approx(0.001)
    assert BumpDepth(1.7, 1.0, 0.5, 0.002, 0.1) == 0.0
    k = 2.5e5
    # In contact, pressed 0.32 mm: the moved face adds k x shift, a recess takes it away.
    assert DisplacedWallForce(80.0, -0.00032, 0.001, k) == pytest.approx(250.0)
    assert DisplacedWallForce(80.0, -0.00032, -0.0001, k) == pytest.approx(-25.0)
    assert DisplacedWallForce(80.0, -0.00032, -0.03, k) == pytest.approx(-80.0)
    # 1 mm away: a 3 mm bump reaches the disc, a 0.5 mm one does not.
    assert DisplacedWallForce(0.0, 0.001, 0.003, k) == pytest.approx(500.0)
    assert DisplacedWallForce(0.0, 0.001, 0.0005, k) == 0.0
    values = StationFaultValues([ParseFault("wall_hole:start_s=1"),
                                 ParseFault("spindle_stall:start_s=1,factor=3")], 1.5)
    np.testing.assert_allclose(values, [-0.03, 3.0])


def _fix_measurements(dut, context, wrench):
    dut.GetInputPort("joint_position_measured").FixValue(context, np.zeros(7))
    dut.GetInputPort("joint_velocity_estimated").FixValue(context, np.ones(7))
    dut.GetInputPort("ft_wrench_S").FixValue(context, wrench)


def test_measurement_faults_spike_freeze_drift_and_nan():
    faults = [ParseFault("ft_spikes:start_s=0.01,duration_s=0.05,period_s=0.01"),
              ParseFault("ft_drift:start_s=0.0,duration_s=0.02,rate_N_per_s=100")]
    dut = MeasurementFaults(faults, 1000.0)
    context = dut.CreateDefaultContext()
    wrench = np.array([0.0, 0, 0, 1, 2, -3])
    _fix_measurements(dut, context, wrench)
    out = dut.GetOutputPort("ft_wrench_S")
    context.SetTime(0.0105)  # sample 10: the first spike, + 500 N, and 1.05 N of drift
    np.testing.assert_allclose(out.Eval(context), wrench + [0, 0, 0, 0, 0, 500 + 1.05])
    context.SetTime(0.0125)  # sample 12: none
    np.testing.assert_allclose(out.Eval(context), wrench + [0, 0, 0, 0, 0, 1.25])
    context.SetTime(0.0215)  # sample 21: the second spike, - 500 N; drift kept at 2 N
    np.testing.assert_allclose(out.Eval(context), wrench + [0, 0, 0, 0, 0, -500 + 2.0])

    dut = MeasurementFaults([ParseFault("ft_dropout:start_s=0.01,duration_s=0.01"),
                             ParseFault("measurement_nan:start_s=0.01,duration_s=0.01,"
                                        "signal=v")], 1000.0)
    context = dut.CreateDefaultContext()
    _fix_measurements(dut, context, wrench)
    simulator = Simulator(dut, context)
    simulator.Initialize()
    simulator.AdvanceTo(0.0095)
    dut.GetInputPort("ft_wrench_S").FixValue(context, wrench + 7.0)
    np.testing.assert_allclose(dut.GetOutputPort("ft_wrench_S").Eval(context), wrench + 7.0)
    simulator.AdvanceTo(0.015)  # frozen at the last sample before the window
    np.testing.assert_allclose(dut.GetOutputPort("ft_wrench_S").Eval(context), wrench)
    assert np.all(np.isnan(dut.GetOutputPort("joint_velocity_estimated").Eval(context)))
    np.testing.assert_array_equal(dut.GetOutputPort("joint_position_measured").Eval(context),
                                  np.zeros(7))
    simulator.AdvanceTo(0.0205)
    np.testing.assert_allclose(dut.GetOutputPort("ft_wrench_S").Eval(context), wrench + 7.0)
    np.testing.assert_array_equal(dut.GetOutputPort("joint_velocity_estimated").Eval(context),
                                  np.ones(7))


def test_command_delay_is_exactly_its_ticks():
    dut = CommandDelay(ParseFault("command_delay:start_s=0.02,duration_s=1,ticks=3"), 500.0)
    context = dut.CreateDefaultContext()
    simulator = Simulator(dut, context)
    seen = {}

    def upstream(value):
        for name in CommandDelay.NAMES:
            dut.GetInputPort(name).FixValue(context, np.full(7, float(value)))

    upstream(-1)
    for k in range(20):
        # Upstream (the supervisor) holds command k over (t_k, t_k+1]: the
        # update at t_k still reads k - 1, as in the closed loop.
        simulator.AdvanceTo(k * 0.002 + 0.001)
        upstream(k)
        seen[k] = dut.GetOutputPort("joint_torque_command").Eval(context)[0]
    assert [seen[k] for k in range(10)] == list(range(10))  # before the window: the input
    # In the window (from t = 0.02 s, tick 10) the output is 3 ticks old.
    assert [seen[k] for k in range(10, 20)] == [k - 3 for k in range(10, 20)], seen


def test_image_fault_hides_the_marker_in_its_window():
    dut = ImageFault(ParseFault("marker_lost:start_s=1,duration_s=1"), 8, 6)
    context = dut.CreateDefaultContext()
    image = ImageRgba8U(8, 6)
    image.mutable_data[:] = 7
    dut.get_input_port().FixValue(context, image)
    assert np.all(dut.get_output_port().Eval(context).data == 7)
    context.SetTime(1.5)
    data = dut.get_output_port().Eval(context).data
    assert np.all(data[:, :, :3] == 128) and np.all(data[:, :, 3] == 255)


def test_camera_offset_shifts_the_cameras_D_wall_by_its_offset():
    # Independent: the plane the camera measures, taken to the world frame
    # with the true and with the believed extrinsics (WallOffset), and D_wall
    # = n . p_disc - c from each.
    s = LoadScenario(name="Short")
    n_W = WallFacePose(s.wall).rotation().matrix()[:, 2]
    offset = -0.003
    believed = ControllerScenario(s, [ParseFault(f"camera_offset:offset_m={offset}")])
    assert believed is not s and s.camera.d_m == LoadScenario(name="Short").camera.d_m
    X_WT = RigidTransform(RotationMatrix(WallFacePose(s.wall).rotation().matrix()
                                         @ np.diag([1.0, -1, -1])),
                          WallFacePose(s.wall).translation() + 0.03 * n_W)  # 30 mm away
    n_C, p_C = np.array([0.0, 0.0, -1.0]), np.array([0.0, 0.0, 0.03 + s.camera.d_m])
    D = {}
    for name, sc in (("true", s), ("believed", believed)):
        c = WallOffset(n_C, p_C, X_WT @ CameraPose_TC(sc.camera), n_W)
        D[name] = float(n_W @ X_WT.translation() - c)
    assert D["true"] == pytest.approx(0.03)
    assert D["believed"] - D["true"] == pytest.approx(offset)


# ---------------------------------------------------------------------------
# The fault matrix's measurements.




# ---------------------------------------------------------------------------
# Closed loops: the fast subset of the matrix.


@pytest.fixture(scope="module")
def near_wall():
    """The quick matrix's scenario (Short, 1 cm from the wall, its physics step)."""
    name, overrides, _ = QuickMatrix(())
    return LoadScenario(name=name, overrides=["camera.enabled=false", *overrides])


def _run(scenario, spec, duration_s):
    return RunScenario(scenario, out_dir=None, replay=False, figures=False, progress=False,
                       duration_s=duration_s, faults=[ParseFault(spec)])


@pytest.mark.slow
def test_wall_bump_retracts_within_the_transient_bound(near_wall):
    s = near_wall
    m, log = _run(s, f"wall_bump:start_s={FAULT_AT}", 3.6)
    assert m["safety_stop"] in ("force_error", "overforce")
    assert 0.0 <= m["safety_trip_time_s"] - FAULT_AT < 0.03
    F_max = 1.5 * s.task.force_N
    assert LongestAbove(log["t"], log["F_contact"], F_max, 0.002) < 0.005
    # The run stopped stop_after_s after the trip, retracted: no contact, the
    # disc back from the wall, no torque sent, the record in the metrics.
    assert m["sim_time_s"] == pytest.approx(m["safety_trip_time_s"] + s.safety.stop_after_s,
                                            abs=0.26)
    assert log["F_contact"][-1] == 0.0 and log["D_wall_true"][-1] > 0.005
    np.testing.assert_array_equal(log["tau_cmd"][-1], np.zeros(7))
    assert m["safety_mode_final"] == "retract" and m["commands_finite"]
    assert m["completed"] is False


@pytest.mark.slow
def test_hole_stops_the_path_and_reapproaches(near_wall):
    s = near_wall
    m, log = _run(s, f"wall_hole:start_s={FAULT_AT}", 3.35)
    trips = m["safety_trips"]
    assert trips[0]["reason"] == "contact_lost" and trips[0]["mode"] == "reapproach"
    delay = trips[0]["time_s"] - FAULT_AT
    assert s.safety.contact_loss_time_s <= delay < s.safety.contact_loss_time_s + 0.01
    after = log["t"] > trips[0]["time_s"] + 0.25
    # The path stopped (the reference holds still), the latch reopened and
    # relatched: the force reference restarts its ramp (a smooth re-contact).
    r_d = log["r_d"][after]
    assert np.max(np.linalg.norm(r_d - r_d[-1], axis=1)) < 1e-4
    assert np.all(log["t_impact"][after] > trips[0]["time_s"])
    assert np.all(log["F_d"][after] < s.task.force_N)
    assert m["contact_force_max_N"] < 1.1 * s.task.force_N
    assert m["completed"] is False and m["safety_stop"] == "contact_lost"


@pytest.mark.slow
def test_spikes_do_not_trip_and_reach_the_sensor(near_wall):
    s = near_wall
    # Grinding (t_impact + w) from 2.6-2.8 s, as the distance's noise latches
    # the transition: from 2.95 s every check is armed.
    start = 2.95
    m, log = _run(s, f"ft_spikes:start_s={start},duration_s=0.3,period_s=0.05", 3.3)
    assert m["impact_time_s"] + s.task.ramp_time_s < start
    assert m["safety_stop"] is None and m["safety_trips"] == []
    assert m["contact_force_max_N"] < 1.1 * s.task.force_N
    # The spikes were there, in what the controller measured.
    spikes = np.abs(log["F_raw"] - np.median(log["F_raw"][log["t"] > start])) > 300
    assert np.count_nonzero(spikes) >= 2








