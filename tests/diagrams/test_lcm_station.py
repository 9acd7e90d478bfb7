"""The LCM interface station and its message conversions (grinding.diagrams.lcm_station)."""

import numpy as np
import pytest
from drake import lcmt_iiwa_command
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator

from conftest import SixJointStatus, quiet_scenario
from grinding.config import LoadScenario, ScenarioError
from grinding.control.wrist_impedance import JointImpedanceCommands
from grinding.diagrams.lcm_station import ImpedanceMismatchError, MakeLcmStation
from grinding.diagrams.station import MakeGrindingStation, MakeStation
from grinding.hardware.lcm_messages import (
    COMPRESSION_PNG,
    PIXEL_FORMAT_GRAY,
    PIXEL_FORMAT_RGB,
    DecodeImageToRgba,
    EncodeRgbaImage,
    MakeStatus,
    WrenchFromLcm,
    WrenchToLcm,
)

Q0 = np.radians([6.49, -23.81, 0.0, 85.11, 19.33, 19.96, -108.24])
SIM_ONLY = ("true_", "plant_state")


def _ports(system):
    inputs = {system.get_input_port(i).get_name(): system.get_input_port(i)
              for i in range(system.num_input_ports())}
    outputs = {system.get_output_port(i).get_name(): system.get_output_port(i)
               for i in range(system.num_output_ports())}
    return inputs, outputs


def _size(port):
    try:
        return port.size()
    except RuntimeError:
        return "abstract"


@pytest.mark.parametrize("camera", [False, True])
def test_ports_are_the_simulated_cells(camera):
    s = LoadScenario(name="Short", overrides=[f"camera.enabled={str(camera).lower()}",
                                               "camera.width=64", "camera.height=48"])
    sim_in, sim_out = _ports(MakeGrindingStation(s))
    lcm_in, lcm_out = _ports(MakeLcmStation(s, DrakeLcm("memq://")))
    assert set(lcm_in) == set(sim_in)
    assert {n: _size(p) for n, p in lcm_in.items()} == {n: _size(p) for n, p in sim_in.items()}
    wanted = {n for n in sim_out if not n.startswith(SIM_ONLY)}
    assert set(lcm_out) == wanted  # no ground truth on hardware
    assert ("camera_rgb" in lcm_out) == camera
    for name in wanted:
        assert _size(lcm_out[name]) == _size(sim_out[name]), name


def test_make_station_follows_the_scenario():
    s = quiet_scenario(name="Short")
    assert MakeStation(s).get_name() == "grinding_station"
    s.hardware.interface = "lcm"
    assert MakeStation(s, lcm=DrakeLcm("memq://")).get_name() == "grinding_lcm_station"


def _fixed_station(scenario, lcm):
    station = MakeLcmStation(scenario, lcm)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    _, k, d = JointImpedanceCommands(scenario)
    station.GetInputPort("joint_position_command").FixValue(context, Q0 + 0.1)
    station.GetInputPort("joint_torque_command").FixValue(context, np.arange(7.0))
    station.GetInputPort("joint_stiffness").FixValue(context, k)
    station.GetInputPort("joint_damping").FixValue(context, d)
    return station, simulator, context


def test_status_and_wrench_reach_the_outputs():
    s = quiet_scenario(name="Short")
    lcm = DrakeLcm("memq://")
    station, simulator, context = _fixed_station(s, lcm)
    v, tau_m, tau_e = np.linspace(-1, 1, 7), np.arange(7.0) * 3, -np.arange(7.0)
    lcm.Publish(s.hardware.status_channel, MakeStatus(
        4000, Q0, v, Q0, Q0, tau_m, np.zeros(7), tau_e).encode())
    wrench = np.array([0.1, 0.2, 0.3, 1.0, 2.0, -80.0])  # tx ty tz fx fy fz
    lcm.Publish(s.hardware.ft_channel, WrenchToLcm(wrench, 4000).encode())
    lcm.HandleSubscriptions(0)
    simulator.Initialize()  # latches what has arrived
    out = {n: station.GetOutputPort(n).Eval(context) for n in (
        "joint_position_measured", "joint_velocity_estimated", "joint_torque_measured",
        "joint_torque_external", "ft_wrench_S")}
    np.testing.assert_array_equal(out["joint_position_measured"], Q0)
    np.testing.assert_array_equal(out["joint_velocity_estimated"], v)
    np.testing.assert_array_equal(out["joint_torque_measured"], tau_m)
    np.testing.assert_array_equal(out["joint_torque_external"], tau_e)
    np.testing.assert_array_equal(out["ft_wrench_S"], wrench)


def test_commands_are_published_when_forced():
    s = quiet_scenario(name="Short")
    lcm = DrakeLcm("memq://")
    station, simulator, context = _fixed_station(s, lcm)
    got = []
    lcm.Subscribe(s.hardware.command_channel, lambda d: got.append(lcmt_iiwa_command.decode(d)))
    simulator.Initialize()
    simulator.AdvanceTo(0.01)
    lcm.HandleSubscriptions(0)
    assert got == []  # nothing unless forced
    publisher = station.GetSubsystemByName("command_publisher")
    publisher.ForcedPublish(publisher.GetMyContextFromRoot(context))
    lcm.HandleSubscriptions(0)
    (msg,) = got
    assert msg.utime == 10000
    np.testing.assert_array_equal(msg.joint_position, Q0 + 0.1)
    np.testing.assert_array_equal(msg.joint_torque, np.arange(7.0))


def test_a_different_commanded_impedance_is_an_error():
    s = quiet_scenario(name="Short")
    station, simulator, context = _fixed_station(s, DrakeLcm("memq://"))
    simulator.AdvanceTo(0.01)  # the scenario's impedance: fine
    _, k, _ = JointImpedanceCommands(s)
    k = k.copy()
    k[5] += 1.0
    station.GetInputPort("joint_stiffness").FixValue(context, k)
    with pytest.raises(ImpedanceMismatchError, match=r"joint_stiffness\[5\] = 11"):
        simulator.AdvanceTo(0.02)


def test_camera_frames_arrive_as_rgba():
    s = LoadScenario(name="Short", overrides=["camera.width=20", "camera.height=16"])
    lcm = DrakeLcm("memq://")
    station, simulator, context = _fixed_station(s, lcm)
    rgba = np.random.default_rng(1).integers(0, 256, (16, 20, 4), dtype=np.uint8)
    simulator.Initialize()
    blank = station.GetOutputPort("camera_rgb").Eval(context)
    assert blank.width() == 20 and blank.height() == 16 and not blank.data.any()
    lcm.Publish(s.hardware.camera_channel, EncodeRgbaImage(rgba, 0).encode())
    lcm.HandleSubscriptions(0)
    simulator.AdvanceTo(0.002)
    np.testing.assert_array_equal(station.GetOutputPort("camera_rgb").Eval(context).data, rgba)


def test_wrench_conversion_round_trip():
    w = np.array([1.5, -2.5, 3.5, 10.0, -20.0, 30.0])
    msg = WrenchToLcm(w, 7)
    assert (msg.fx, msg.fy, msg.fz, msg.tx, msg.ty, msg.tz) == (10.0, -20.0, 30.0, 1.5, -2.5, 3.5)
    np.testing.assert_array_equal(WrenchFromLcm(msg), w)


def test_image_decoding_formats():
    import cv2

    rng = np.random.default_rng(2)
    rgb = rng.integers(0, 256, (5, 7, 3), dtype=np.uint8)
    msg = EncodeRgbaImage(np.dstack([rgb, np.full((5, 7), 255, np.uint8)]), 0)
    msg.pixel_format, msg.row_stride = PIXEL_FORMAT_RGB, 7 * 3 + 3  # padded rows
    msg.data = b"".join(r.tobytes() + b"\0\0\0" for r in rgb)
    msg.size = len(msg.data)
    out = DecodeImageToRgba(msg)
    np.testing.assert_array_equal(out[:, :, :3], rgb)
    assert np.all(out[:, :, 3] == 255)
    gray = rng.integers(0, 256, (5, 7), dtype=np.uint8)
    msg.pixel_format, msg.row_stride, msg.data = PIXEL_FORMAT_GRAY, 7, gray.tobytes()
    np.testing.assert_array_equal(DecodeImageToRgba(msg)[:, :, 1], gray)
    ok, png = cv2.imencode(".png", rgb[:, :, ::-1])
    msg.pixel_format, msg.compression_method, msg.data = PIXEL_FORMAT_RGB, COMPRESSION_PNG, \
        png.tobytes()
    np.testing.assert_array_equal(DecodeImageToRgba(msg)[:, :, :3], rgb)
    msg.compression_method, msg.data = 0, b"\0" * 10
    with pytest.raises(ValueError, match="cannot hold 5 rows"):
        DecodeImageToRgba(msg)


@pytest.mark.parametrize("override,field", [
    ("hardware.interface=fri", "hardware.interface"),
    ("hardware.fri_cycle_s=0.0005", "hardware.fri_cycle_s"),
    ("hardware.command_wait_fraction=1.0", "hardware.command_wait_fraction"),
    ("hardware.ft_source=netft", "hardware.ft_source"),
    ("hardware.max_missed_cycles=0", "hardware.max_missed_cycles"),
    ("hardware.hold_stiffness_Nm_per_rad=[1, 2]", "hardware.hold_stiffness_Nm_per_rad"),
    ("hardware.fri_port=70000", "hardware.fri_port"),
])
def test_bad_hardware_fields_name_themselves(override, field):
    with pytest.raises(ScenarioError, match=field.replace(".", r"\.")):
        LoadScenario(overrides=[override])


def test_lcm_timing_is_checked_only_for_the_lcm_interface():
    fast = ["control.rate_hz=1000", "plant.time_step=0.001"]
    LoadScenario(overrides=fast)  # simulation: fine
    with pytest.raises(ScenarioError, match="'hardware.fri_cycle_s'.*multiple of it"):
        LoadScenario(overrides=[*fast, "hardware.interface=lcm"])
    with pytest.raises(ScenarioError, match="max_missed_cycles"):
        LoadScenario(overrides=["hardware.interface=lcm", "hardware.fri_cycle_s=0.001",
                                 "plant.time_step=0.001", "hardware.max_missed_cycles=1"])
    LoadScenario(overrides=["hardware.interface=lcm", "hardware.fri_cycle_s=0.001", *fast])


# ---------------------------------------------------------------------------
# A controller never dies from a message.



def test_a_six_joint_status_reaching_the_station_unchecked_is_nan_not_an_exit():
    """(pydrake's IiwaStatusReceiver, which the station used before, exited the process:
    SystemExit passes ``except Exception``.) NaN measurements make the supervisor hold."""
    s = quiet_scenario(name="Short")
    lcm = DrakeLcm("memq://")
    station, simulator, context = _fixed_station(s, lcm)
    lcm.Publish(s.hardware.status_channel, SixJointStatus(0))
    lcm.HandleSubscriptions(0)
    simulator.Initialize()
    for name in ("joint_position_measured", "joint_velocity_estimated",
                 "joint_torque_measured", "joint_torque_external"):
        assert np.all(np.isnan(station.GetOutputPort(name).Eval(context))), name


def test_the_measurements_read_zero_before_the_first_status():
    s = quiet_scenario(name="Short")
    station, simulator, context = _fixed_station(s, DrakeLcm("memq://"))
    simulator.Initialize()
    np.testing.assert_array_equal(
        station.GetOutputPort("joint_position_measured").Eval(context), np.zeros(7))
