"""The LCM interface station, its message conversions and the status-clocked loop."""

import numpy as np
import pytest
from drake import lcmt_iiwa_command
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator

from conftest import quiet_scenario
from grinding.config import LoadScenario, ScenarioError
from grinding.control.wrist_impedance import JointImpedanceCommands
from grinding.diagrams.controller import MakeController
from grinding.diagrams.lcm_loop import LcmControllerLoop
from grinding.diagrams.lcm_station import ImpedanceMismatchError, MakeLcmStation
from grinding.diagrams.station import InitializeContext, MakeGrindingStation, MakeStation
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


def test_each_status_is_answered_by_the_command_computed_from_it():
    """Through LCM, the controller's first commands equal its direct outputs."""
    s = quiet_scenario(name="Short")
    lcm = DrakeLcm("memq://")
    loop = LcmControllerLoop(s, lcm)
    got = []
    lcm.Subscribe(s.hardware.command_channel, lambda d: got.append(lcmt_iiwa_command.decode(d)))
    wrench = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -30.0])
    q = Q0 + np.array([0.02, -0.01, 0.0, 0.01, 0.0, 0.0, 0.0])  # off the path: a real command
    for k in range(3):
        lcm.Publish(s.hardware.ft_channel, WrenchToLcm(wrench, 2000 * k).encode())
        lcm.Publish(s.hardware.status_channel, MakeStatus(
            2000 * k, q, np.zeros(7), q, q, np.zeros(7), np.zeros(7), np.zeros(7)).encode())
        lcm.HandleSubscriptions(0)
        assert len(got) == k + 1  # one status in, one command out
    assert [m.utime for m in got] == [0, 2000, 4000]
    assert loop.failure is None
    # Independently: the controller alone, inputs fixed, after its t = 0 tick.
    controller = MakeController(s)
    sim = Simulator(controller)
    context = sim.get_mutable_context()
    controller.GetInputPort("joint_position_measured").FixValue(context, q)
    controller.GetInputPort("joint_velocity_estimated").FixValue(context, np.zeros(7))
    controller.GetInputPort("ft_wrench_S").FixValue(context, wrench)
    InitializeContext(controller, context, s)  # as LcmControllerLoop seeds its whole diagram
    sim.Initialize()
    sim.AdvancePendingEvents()
    tau = controller.GetOutputPort("joint_torque_command").Eval(context)
    q_cmd = controller.GetOutputPort("joint_position_command").Eval(context)
    np.testing.assert_allclose(got[0].joint_torque, tau, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(got[0].joint_position, q_cmd, rtol=1e-12, atol=1e-12)
    assert np.max(np.abs(tau)) > 1.0  # a real command [N.m], not zeros


# ---------------------------------------------------------------------------
# One controller at a time.


def _status(utime: int) -> bytes:
    return MakeStatus(utime, Q0, np.zeros(7), Q0, Q0, np.zeros(7), np.zeros(7),
                      np.zeros(7)).encode()


def _foreign(utime: int) -> bytes:
    from grinding.hardware.lcm_messages import MakeCommand

    return MakeCommand(utime, Q0, np.zeros(7)).encode()


def test_the_controller_refuses_to_start_when_another_one_commands():
    s = quiet_scenario(name="Short")
    lcm = DrakeLcm("memq://")
    loop = LcmControllerLoop(s, lcm, listen_s=0.01)  # 5 FRI cycles
    heard = []
    lcm.Subscribe(s.hardware.command_channel, lambda d: heard.append(d))
    for k in range(10):
        lcm.Publish(s.hardware.status_channel, _status(2000 * k))
        if k == 3:
            lcm.Publish(s.hardware.command_channel, _foreign(123000))
        lcm.HandleSubscriptions(0)
    assert loop.refused is not None and loop.done
    assert "another controller is commanding on LWR_COMMAND" in loop.refused
    assert loop.commands == 0 and len(heard) == 1  # it never published
    assert loop.foreign_commands == 1


def test_the_controller_listens_then_starts_and_knows_its_own_commands():
    s = quiet_scenario(name="Short")
    lcm = DrakeLcm("memq://")
    loop = LcmControllerLoop(s, lcm, listen_s=0.01)
    for k in range(20):
        lcm.Publish(s.hardware.status_channel, _status(2000 * k))
        lcm.HandleSubscriptions(0)
    assert loop.refused is None and loop.failure is None
    assert loop.commands == 15  # the first 5 statuses were listened to
    assert loop.time_s == pytest.approx(14 * 0.002)
    assert loop.foreign_commands == 0  # its own, heard back, are its own


def test_a_second_controller_started_later_stops_the_first():
    s = quiet_scenario(name="Short")
    lcm = DrakeLcm("memq://")
    loop = LcmControllerLoop(s, lcm)
    for k in range(5):
        lcm.Publish(s.hardware.status_channel, _status(2000 * k))
        lcm.HandleSubscriptions(0)
    # The other one started at the same status: the same utimes as ours.
    lcm.Publish(s.hardware.command_channel, _foreign(2000))
    lcm.HandleSubscriptions(0)
    assert loop.done and loop.refused is None
    assert loop.failure.startswith("another controller's command heard on LWR_COMMAND")
    commands = loop.commands
    lcm.Publish(s.hardware.status_channel, _status(2000 * 5))
    lcm.HandleSubscriptions(0)
    assert loop.commands == commands == 5  # stopped commanding


def test_grinding_sim_exits_2_when_another_controller_is_on_the_channel(monkeypatch, capsys,
                                                                        tmp_path):
    """A bridge's statuses and another controller's commands on the bus (scripted, in
    process: no socket is opened)."""
    import grinding.evaluation.hardware_runs as hardware_runs
    from grinding.apps.sim import main

    class BusWithAnotherController(DrakeLcm):
        def __init__(self, url):
            super().__init__("memq://")
            self.k = 0

        def HandleSubscriptions(self, timeout_millis):
            self.Publish("LWR_STATUS", _status(2000 * self.k))
            self.Publish("LWR_COMMAND", _foreign(2000 * self.k))
            self.k += 1
            return super().HandleSubscriptions(0)

    monkeypatch.setattr(hardware_runs, "DrakeLcm", BusWithAnotherController)
    out = tmp_path / "run"
    code = main(["--scenario-name", "Short", "--quiet", "--no-replay", "--out", str(out),
                 "--set", "hardware.interface=lcm",
                 "--set", "hardware.lcm_url=udpm://239.255.76.67:7667?ttl=0"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("grinding-sim: error: ")
    assert "hardware.command_channel" in err[0] and "another controller" in err[0]
    assert not (out / "metrics.json").exists()
    assert (out / "lcm.log").is_file()  # what was heard


# ---------------------------------------------------------------------------
# A controller never dies from a message.


def _six_joint_status(utime: int) -> bytes:
    from drake import lcmt_iiwa_status

    msg = lcmt_iiwa_status()
    msg.utime, msg.num_joints = utime, 6
    for name in ("joint_position_measured", "joint_velocity_estimated",
                 "joint_position_commanded", "joint_position_ipo", "joint_torque_measured",
                 "joint_torque_commanded", "joint_torque_external"):
        setattr(msg, name, [0.0] * 6)
    return msg.encode()


def _commands_on(lcm, s):
    got = []
    lcm.Subscribe(s.hardware.command_channel, lambda d: got.append(lcmt_iiwa_command.decode(d)))
    return got


def test_a_six_joint_status_reaching_the_station_unchecked_is_nan_not_an_exit():
    """(pydrake's IiwaStatusReceiver, which the station used before, exited the process:
    SystemExit passes ``except Exception``.) NaN measurements make the supervisor hold."""
    s = quiet_scenario(name="Short")
    lcm = DrakeLcm("memq://")
    station, simulator, context = _fixed_station(s, lcm)
    lcm.Publish(s.hardware.status_channel, _six_joint_status(0))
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


def test_the_arm_kinematics_are_computed_once_per_status():
    """The status's outputs depend on the message alone, not on time: the F/T filter's
    step between two statuses (1 kHz against 500 Hz) computes nothing of the arm again."""
    from grinding.framework.callback_times import CallbackTimes

    s = quiet_scenario(name="Short")
    lcm = DrakeLcm("memq://")
    with CallbackTimes(clock=None) as times:
        loop = LcmControllerLoop(s, lcm)
    for k in range(6):
        lcm.Publish(s.hardware.status_channel, _status(2000 * k))
        lcm.HandleSubscriptions(0)
    assert loop.statuses == 6 and loop.failure is None
    assert times.calls["controller:DirectKinematics"] == 6
    assert times.calls["station:StatusReceiver"] == 6


def test_a_six_joint_status_stops_the_controller_cleanly_and_asks_for_a_hold():
    s = quiet_scenario(name="Short")
    lcm = DrakeLcm("memq://")
    loop = LcmControllerLoop(s, lcm)
    got = _commands_on(lcm, s)
    for k in range(3):
        lcm.Publish(s.hardware.status_channel, _status(2000 * k))
        lcm.HandleSubscriptions(0)
    lcm.Publish(s.hardware.status_channel, _six_joint_status(6000))
    lcm.HandleSubscriptions(0)
    assert loop.done and loop.refused_statuses == 1
    assert loop.failure == "refused a status on LWR_STATUS: a status of 6 joints, expected 7"
    assert [m.num_joints for m in got] == [7, 7, 7, 0]  # then a hold request
    assert got[-1].utime == 4000 and loop.hold_requests == 1 and loop.foreign_commands == 0
    lcm.Publish(s.hardware.status_channel, _status(8000))
    lcm.HandleSubscriptions(0)
    assert loop.commands == 3 and len(got) == 4  # stopped commanding


def test_a_status_far_ahead_is_refused_not_caught_up_with():
    s = quiet_scenario(name="Short")
    lcm = DrakeLcm("memq://")
    loop = LcmControllerLoop(s, lcm)
    got = _commands_on(lcm, s)
    for k in range(3):
        lcm.Publish(s.hardware.status_channel, _status(2000 * k))
        lcm.HandleSubscriptions(0)
    lcm.Publish(s.hardware.status_channel, _status(4000 + 1_500_000))  # 1.5 s ahead
    lcm.HandleSubscriptions(0)
    assert loop.done and "1.500 s after the last (4000)" in loop.failure
    assert "hardware.max_status_gap_s" in loop.failure
    assert loop.statuses == 3 and loop.time_s == pytest.approx(0.004)  # no ticks caught up
    assert got[-1].num_joints == 0  # the hold request
    # Within the bound (lost packets), statuses are followed.
    other = LcmControllerLoop(s, DrakeLcm("memq://"))
    bus = other._bus
    for utime in (0, 2000, 2000 + round(s.hardware.max_status_gap_s * 1e6)):
        bus.Publish(s.hardware.status_channel, _status(utime))
        bus.HandleSubscriptions(0)
    assert other.failure is None and other.statuses == 3


def test_a_non_finite_status_reaches_the_supervisor_which_holds():
    from grinding.control.safety import Mode, Reason

    s = quiet_scenario(name="Short")
    s.hardware.interface = "lcm"  # the supervisor holds at the bridge's impedance
    lcm = DrakeLcm("memq://")
    loop = LcmControllerLoop(s, lcm)
    for k in range(6):
        q = Q0.copy()
        if k >= 3:
            q[2] = np.nan
        lcm.Publish(s.hardware.status_channel, MakeStatus(
            2000 * k, q, np.zeros(7), q, q, np.zeros(7), np.zeros(7), np.zeros(7)).encode())
        lcm.HandleSubscriptions(0)
    context = loop.loop.controller.GetMyContextFromRoot(loop.simulator.get_context())
    status = loop.loop.controller.GetOutputPort("safety_status").Eval(context)
    assert Mode(int(status[0])) == Mode.HOLD and Reason(int(status[1])) == Reason.NON_FINITE
    assert loop.failure is None and loop.commands == 6  # commanding the hold


def test_an_undecodable_wrench_becomes_a_nan_the_supervisor_holds_on():
    from grinding.control.safety import Mode, Reason

    s = quiet_scenario(name="Short")
    s.hardware.interface = "lcm"  # the supervisor holds at the bridge's impedance
    lcm = DrakeLcm("memq://")
    loop = LcmControllerLoop(s, lcm)
    for k in range(4):
        lcm.Publish(s.hardware.ft_channel, b"\x00" * 7 if k == 2 else
                    WrenchToLcm(np.zeros(6), 2000 * k).encode())
        lcm.Publish(s.hardware.status_channel, _status(2000 * k))
        lcm.HandleSubscriptions(0)
    context = loop.loop.controller.GetMyContextFromRoot(loop.simulator.get_context())
    status = loop.loop.controller.GetOutputPort("safety_status").Eval(context)
    assert Mode(int(status[0])) == Mode.HOLD and Reason(int(status[1])) == Reason.NON_FINITE


def test_a_controller_that_hears_another_commands_a_hold():
    s = quiet_scenario(name="Short")
    lcm = DrakeLcm("memq://")
    loop = LcmControllerLoop(s, lcm)
    got = _commands_on(lcm, s)
    for k in range(5):
        lcm.Publish(s.hardware.status_channel, _status(2000 * k))
        lcm.HandleSubscriptions(0)
    lcm.Publish(s.hardware.command_channel, _foreign(8001))  # a stranger: utime + 1
    lcm.HandleSubscriptions(0)
    assert loop.done and "asked the bridge to hold" in loop.failure
    assert got[-1].num_joints == 0 and got[-1].num_torques == 0 and got[-1].utime == 8000
    assert loop.foreign_commands == 1  # its own hold request, heard back, is its own


def test_run_on_lcm_writes_its_outputs_after_a_malformed_status(tmp_path):
    import json

    from grinding.evaluation.hardware_runs import RunOnLcm

    class BridgeThatSendsSixJoints(DrakeLcm):
        def __init__(self):
            super().__init__("memq://")
            self.k = 0

        def HandleSubscriptions(self, timeout_millis):
            self.Publish("LWR_STATUS", _six_joint_status(2000 * self.k) if self.k == 40
                         else _status(2000 * self.k))
            self.k += 1
            return super().HandleSubscriptions(0)

    s = quiet_scenario(name="Short")
    s.hardware.interface = "lcm"
    m, log = RunOnLcm(s, tmp_path, lcm=BridgeThatSendsSixJoints(), figures=False,
                      progress=False, listen_s=0.0)
    assert not m["completed"] and "a status of 6 joints" in m["failure"]
    written = json.loads((tmp_path / "metrics.json").read_text())
    assert written["failure"] == m["failure"] and (tmp_path / "log.npz").is_file()
    assert (tmp_path / "lcm.log").is_file()
