"""The controller's status-clocked loop (grinding.diagrams.lcm_loop): one status in,
one command out; one controller at a time; no message ends it."""

import numpy as np
import pytest
from drake import lcmt_iiwa_command
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator

from conftest import SixJointStatus, quiet_scenario
from grinding.diagrams.controller import MakeController
from grinding.diagrams.lcm_loop import LcmControllerLoop
from grinding.diagrams.station import InitializeContext
from grinding.hardware.lcm_messages import MakeStatus, WrenchToLcm

Q0 = np.radians([6.49, -23.81, 0.0, 85.11, 19.33, 19.96, -108.24])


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


def _commands_on(lcm, s):
    got = []
    lcm.Subscribe(s.hardware.command_channel, lambda d: got.append(lcmt_iiwa_command.decode(d)))
    return got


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
    lcm.Publish(s.hardware.status_channel, SixJointStatus(6000))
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
            self.Publish("LWR_STATUS", SixJointStatus(2000 * self.k) if self.k == 40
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
