"""The FRI bridge: its cycle, its safety, and the chain against the simulated KRC.

The core is driven packet by packet on an in-process bus (memq) with a fake
clock and a scripted controller; the UDP tests use 127.0.0.1 only.
"""

import dataclasses
import math
import re
import socket
import threading

import numpy as np
import pytest
from drake import lcmt_force_torque, lcmt_iiwa_status
from pydrake.lcm import DrakeLcm

from conftest import MeasurementPacket
from grinding.config import LoadScenario
from grinding.diagrams.station import InitializeContext, MakeGrindingStation
from grinding.hardware import fri_packets as fri
from grinding.hardware.fri_bridge import BridgeConfig, BridgeState, FriBridgeCore, FriBridgeUdp
from grinding.hardware.lcm_messages import MakeCommand
from grinding.hardware.simulated_krc import SimulatedKrc
from grinding.model.kinematics import StartPose

N = 5  # max_missed_cycles in these tests
CYCLE = 0.002
Q0 = StartPose(LoadScenario(name="Short"))  # the simulated KRC starts there
STEP = 1e-3  # the scripted controller's setpoint encodes the status it answers


@pytest.fixture(scope="module")
def scenario():
    return LoadScenario(name="Short", overrides=[
        "camera.enabled=false", "ft_sensor.force_noise_std_N=0",
        "ft_sensor.torque_noise_std_Nm=0", f"hardware.max_missed_cycles={N}"])


@pytest.fixture(scope="module")
def config(scenario):
    # In one process with its controller the bridge does not wait for a command: the
    # controller answers while the bus is handled, or never (the fake clocks stand still).
    return dataclasses.replace(BridgeConfig.FromScenario(scenario), command_wait_s=0.0)


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


class ScriptedController:
    """Answers each status with q = q0 + step * (its cycle) and tau = 0.5 N.m."""

    def __init__(self, lcm, config, step=STEP):
        self.lcm = lcm
        self.config = config
        self.step = step
        self.enabled = True
        self.poison = None  # "nan_q" / "inf_tau": the next command is invalid
        self.statuses: list[lcmt_iiwa_status] = []
        self.wrenches: list[lcmt_force_torque] = []
        lcm.Subscribe(config.status_channel, self._on_status)
        lcm.Subscribe(config.ft_channel,
                      lambda d: self.wrenches.append(lcmt_force_torque.decode(d)))

    def _on_status(self, data):
        msg = lcmt_iiwa_status.decode(data)
        self.statuses.append(msg)
        if not self.enabled:
            return
        cycle = msg.utime // round(CYCLE * 1e6)
        q = Q0 + self.step * cycle
        tau = np.full(7, 0.5) if self.step else np.zeros(7)
        if self.poison == "nan_q":
            q = q.copy()
            q[4] = math.nan
        elif self.poison == "inf_tau":
            tau = tau.copy()
            tau[1] = math.inf
        self.poison = None
        self.lcm.Publish(self.config.command_channel, MakeCommand(msg.utime, q, tau).encode())


def Measurement(seq, q=Q0, quality=fri.QUALITY_PERFECT, state=fri.STATE_CMD, ft=None):
    p = MeasurementPacket(seq, q, quality, state, ft)
    p["data"]["q_cmd"] = Q0  # the KRC's own setpoint stays q0
    return fri.Encode(p)


class Rig:
    """A bridge core, a bus, a clock and a scripted controller."""

    def __init__(self, config):
        self.lcm = DrakeLcm("memq://")
        self.clock = Clock()
        self.core = FriBridgeCore(config, self.lcm, clock=self.clock)
        self.controller = ScriptedController(self.lcm, config)
        self.seq = 100
        self.replies = []  # decoded replies (None: not answered)
        self.reply_cycles = []  # the FRI cycle of each (packets since the first)

    def cycle(self, seq_step=1, dt=CYCLE, **kwargs):
        self.seq += seq_step
        self.clock.t += dt
        data = self.core.OnMeasurement(Measurement(self.seq, **kwargs))
        reply = None if data is None else fri.DecodeCommand(data)
        self.replies.append(reply)
        self.reply_cycles.append(self.seq - 101)
        return reply


def IsHold(reply, config, q_hold):
    cmd = reply["cmd"]
    return (np.all(cmd["tau_add"] == 0)
            and np.allclose(cmd["stiffness"], config.hold_stiffness)
            and np.allclose(cmd["q"], q_hold, atol=1e-6))


def test_normal_cycle_forwards_the_answer_with_the_configured_impedance(config):
    rig = Rig(config)
    for _ in range(3):
        reply = rig.cycle()
    assert rig.core.state == BridgeState.ARMED
    assert int(reply["head"]["refl_seq"]) == rig.seq
    cmd = reply["cmd"]
    assert int(cmd["flags"]) == fri.CMD_JNTPOS | fri.CMD_JNTTRQ | fri.CMD_JNTSTIFF | fri.CMD_JNTDAMP
    # The answer to this very status (the third: cycle 2).
    np.testing.assert_allclose(cmd["q"], Q0 + 2 * STEP, atol=1e-6)
    np.testing.assert_allclose(cmd["tau_add"], 0.5)
    # Zero on the positioning joints, high on E1, k_i / d_i on the wrist.
    expected_k = [0, 0, 2000, 0, 10, 10, 10]
    np.testing.assert_allclose(cmd["stiffness"], expected_k)
    np.testing.assert_allclose(cmd["damping"], [0, 0, 0.7, 0, 1.0, 1.0, 1.0])
    assert int(reply["krl"]["int"][0]) == BridgeState.ARMED
    # Status: utime counts cycles, velocity is the backward difference.
    status = rig.controller.statuses
    assert [s.utime for s in status] == [0, 2000, 4000]
    np.testing.assert_allclose(status[-1].joint_position_measured, np.float32(Q0))
    np.testing.assert_allclose(status[-1].joint_velocity_estimated, 0.0)
    np.testing.assert_allclose(status[-1].joint_torque_measured, np.arange(7.0))
    np.testing.assert_allclose(status[-1].joint_torque_external, -np.arange(7.0))
    np.testing.assert_allclose(status[-1].joint_position_commanded, Q0 + STEP, atol=1e-6)
    # F/T from the KRL reals (fx fy fz tx ty tz).
    w = rig.controller.wrenches[-1]
    np.testing.assert_allclose([w.fx, w.fy, w.fz, w.tx, w.ty, w.tz],
                               np.float32([1, 2, -60, 0.1, 0.2, 0.3]))


def test_velocity_is_the_backward_difference_over_lost_cycles(config):
    rig = Rig(config)
    rig.cycle(q=Q0)
    rig.cycle(seq_step=3, dt=3 * CYCLE, q=Q0 + 0.006)
    status = rig.controller.statuses[-1]
    assert status.utime == 3 * 2000
    np.testing.assert_allclose(status.joint_velocity_estimated, 0.006 / (3 * CYCLE), rtol=1e-4)


def _run_fault(config, fault: str):
    """10 healthy cycles, then the fault; returns (rig, first faulty cycle index)."""
    rig = Rig(config)
    for _ in range(10):
        rig.cycle()
    assert rig.core.state == BridgeState.ARMED
    onset = len(rig.replies)
    if fault == "dropped packets":
        rig.cycle(seq_step=N + 1, dt=(N + 1) * CYCLE)  # N packets lost on the way
    elif fault == "delayed packets":
        rig.cycle(dt=N * CYCLE)  # in sequence, but N cycles late
    elif fault == "controller stops publishing":
        rig.controller.enabled = False
    elif fault == "NaN in a command":
        rig.controller.poison = "nan_q"
    elif fault == "inf torque in a command":
        rig.controller.poison = "inf_tau"
    elif fault == "FRI quality drop":
        rig.cycle(quality=fri.QUALITY_BAD)
    elif fault == "NaN in the measurement":
        q = Q0.copy()
        q[2] = math.nan
        rig.cycle(q=q)
    elif fault == "NaN in the F/T wrench":
        rig.cycle(ft=[0, 0, math.nan, 0, 0, 0])
    for _ in range(2 * N):
        rig.cycle()
    return rig, onset


FAULTS = ["dropped packets", "delayed packets", "controller stops publishing",
          "NaN in a command", "inf torque in a command", "FRI quality drop",
          "NaN in the measurement", "NaN in the F/T wrench"]


@pytest.mark.parametrize("fault", FAULTS)
def test_each_fault_ends_in_a_safe_hold_within_the_configured_cycles(config, fault):
    rig, onset = _run_fault(config, fault)
    core = rig.core
    assert core.state == BridgeState.HOLD, fault
    assert core.hold_reason
    hold_at = next(i for i, r in enumerate(rig.replies)
                   if r is not None and int(r["krl"]["int"][0]) == BridgeState.HOLD)
    assert onset <= hold_at <= onset + N, (fault, onset, hold_at)
    q_hold = rig.replies[hold_at]["cmd"]["q"].copy()
    # The hold is the measured position (the last valid one), zero torque, hold stiffness.
    np.testing.assert_allclose(q_hold, np.float32(Q0), atol=1e-6)
    for reply in rig.replies[hold_at:]:
        assert IsHold(reply, config, q_hold), fault
    # Nothing sent from stale data: every setpoint forwarded before the hold
    # answers a status at most N - 1 cycles old, and is finite.
    for reply, cycle in zip(rig.replies[:hold_at], rig.reply_cycles[:hold_at], strict=True):
        answered = round((float(reply["cmd"]["q"][0]) - Q0[0]) / STEP)
        assert 0 <= cycle - answered < N, (fault, cycle, answered)
        assert np.all(np.isfinite(reply["cmd"]["q"]))
        assert np.all(np.isfinite(reply["cmd"]["tau_add"]))


def test_hold_resumes_only_when_rearmed(config):
    rig = Rig(config)
    rig.cycle()
    assert not rig.core.Rearm()  # armed: a re-arm now cannot pre-empt a later hold
    rig, _ = _run_fault(config, "FRI quality drop")
    for _ in range(3):
        rig.cycle()
    assert rig.core.state == BridgeState.HOLD  # healthy again, still holding
    assert rig.core.Rearm()
    reply = rig.cycle()
    assert rig.core.state == BridgeState.ARMED
    assert np.all(reply["cmd"]["tau_add"] == np.float32(0.5))
    assert [e for _, e in rig.core.events][-3:] == [
        "hold: FRI quality BAD below OK", "re-armed: waiting for fresh data", "armed"]


def test_rearm_waits_for_fresh_data(config):
    rig, _ = _run_fault(config, "controller stops publishing")
    rig.core.Rearm()
    rig.cycle()
    assert rig.core.state == BridgeState.WAITING  # no command yet: still holding
    assert IsHold(rig.replies[-1], config, rig.replies[-2]["cmd"]["q"])
    rig.controller.enabled = True
    rig.cycle()
    assert rig.core.state == BridgeState.ARMED


def test_limits_are_enforced_on_every_packet(config):
    rig = Rig(config)
    rig.cycle()
    # A setpoint beyond the soft limit is clipped; torques beyond theirs too.
    cmd = MakeCommand(2000, Q0 + np.array([0, 0, 0, 0, 0, 0, 10.0]),
                      np.array([500.0, 0, 0, 0, 0, 0, -90.0]))
    rig.lcm.Publish(config.command_channel, cmd.encode())
    rig.controller.enabled = False
    reply = rig.cycle()["cmd"]
    assert reply["q"][6] == pytest.approx(config.q_upper[6], abs=1e-6)
    assert reply["tau_add"][0] == pytest.approx(config.tau_max[0])
    assert reply["tau_add"][6] == pytest.approx(-config.tau_max[6])
    assert rig.core.stats.clipped == 1
    rig.controller.enabled = True
    # A measured position beyond the soft limit holds.
    q = Q0.copy()
    q[1] = config.q_upper[1] + 0.01
    rig.cycle(q=q)
    assert rig.core.state == BridgeState.HOLD and "soft limit" in rig.core.hold_reason


def test_contact_force_above_the_maximum_holds(config):
    rig = Rig(config)
    rig.cycle()
    rig.cycle(ft=[0, 0, -(config.max_contact_force_N + 1), 0, 0, 0])
    assert rig.core.state == BridgeState.HOLD
    assert "contact force" in rig.core.hold_reason


def test_monitor_mode_mirrors_the_krc(config):
    rig = Rig(config)
    reply = rig.cycle(state=fri.STATE_MON)
    assert rig.core.state == BridgeState.WAITING
    np.testing.assert_allclose(reply["cmd"]["q"], np.float32(Q0))
    assert np.all(reply["cmd"]["tau_add"] == 0)


def test_old_duplicate_and_malformed_packets_are_not_answered(config):
    rig = Rig(config)
    rig.cycle()
    rig.cycle()
    assert rig.cycle(seq_step=0) is None  # the same packet again
    assert rig.cycle(seq_step=-1) is None  # an older one
    assert rig.core.OnMeasurement(b"\x00" * 20) is None
    assert rig.core.stats.ignored_old == 2 and rig.core.stats.malformed == 1
    assert rig.core.state == BridgeState.ARMED


def test_without_any_valid_measurement_only_the_krc_is_mirrored(config):
    rig = Rig(config)
    q = np.full(7, math.nan)
    data = rig.core.OnMeasurement(Measurement(1, q=q))
    # No valid position yet: the KRC's own commanded position is mirrored.
    np.testing.assert_allclose(fri.DecodeCommand(data)["cmd"]["q"], np.float32(Q0))
    p = fri.DecodeMeasurement(Measurement(2, q=q))
    p["data"]["q_cmd"] = math.nan
    assert rig.core.OnMeasurement(fri.Encode(p)) is None  # nothing valid to send
    assert rig.controller.statuses == []  # no status from invalid data
    assert rig.core.state == BridgeState.WAITING


# ---------------------------------------------------------------------------
# Over UDP, against the simulated KRC.


def _udp_chain(scenario, config, script=None, cycles=100):
    """The bridge on 127.0.0.1 against the simulated KRC; ``script(k, packet, controller)``
    runs before each measurement is sent and returns False to drop it."""
    lcm = DrakeLcm("memq://")
    krc_box = {}
    core = FriBridgeCore(config, lcm, clock=lambda: krc_box["krc"].time_s)
    controller = ScriptedController(lcm, config, step=0.0)  # holds q0, no torque
    udp = FriBridgeUdp(core, "127.0.0.1", 0, silence_timeout_s=1.0)
    inject = None if script is None else (lambda k, packet: script(k, packet, controller))
    krc = SimulatedKrc(scenario, udp.address, MakeGrindingStation(scenario),
                       lambda st, c: InitializeContext(st, c, scenario), inject=inject)
    krc_box["krc"] = krc
    stop = threading.Event()
    thread = threading.Thread(target=udp.Serve, args=(stop,), daemon=True)
    thread.start()
    try:
        krc.Run(cycles * CYCLE)
    finally:
        stop.set()
        thread.join(timeout=5)
        udp.Close()
        krc.Close()
    return core, krc, controller


def test_bridge_against_the_simulated_krc(scenario, config):
    core, krc, controller = _udp_chain(scenario, config)
    assert krc.cycles == 100 and krc.misses == 0
    assert krc.quality == fri.QUALITY_PERFECT and krc.failure is None
    assert core.stats.replies == 100 and core.state == BridgeState.ARMED
    status = controller.statuses
    assert [s.utime for s in status] == [2000 * k for k in range(100)]
    # The status carries the simulated arm's positions (float32 on the wire).
    q_end = krc.station.GetOutputPort("joint_position_measured").Eval(krc.station_context)
    assert np.max(np.abs(np.array(status[-1].joint_position_measured) - q_end)) < 1e-3
    assert np.max(np.abs(np.array(status[0].joint_position_measured) - Q0)) < 1e-6
    # Held near q0 by the wrist and E1 stiffness, gravity by the driver.
    assert np.max(np.abs(q_end - Q0)) < 0.02


def _drop(k, packet, controller):
    return not 40 <= k < 40 + N + 2


def _stop(k, packet, controller):
    controller.enabled = k < 40
    return True


def _nan(k, packet, controller):
    if k == 40:
        controller.poison = "nan_q"
    return True


def _quality(k, packet, controller):
    if k >= 40:
        packet["intf"]["quality"] = fri.QUALITY_BAD
    return True


@pytest.mark.parametrize("script,reason,misses", [
    (_drop, "measurement packets lost", N + 2),
    (_stop, "no fresh command", 0),
    (_nan, "non-finite joint position", 0),
    (_quality, "quality BAD", 0),
])
def test_faults_on_the_wire_hold_the_simulated_arm(scenario, config, script, reason, misses):
    core, krc, _ = _udp_chain(scenario, config, script)
    assert core.state == BridgeState.HOLD and reason in core.hold_reason
    (hold_utime, _) = next(e for e in core.events if e[1].startswith("hold"))
    assert 40 * 2000 <= hold_utime <= (40 + N + 2) * 2000
    assert krc.misses == misses
    # The KRC executes the hold: zero torque, the hold stiffness.
    tau = krc.station.GetInputPort("joint_torque_command").Eval(krc.station_context)
    k = krc.station.GetInputPort("joint_stiffness").Eval(krc.station_context)
    assert np.all(tau == 0)
    np.testing.assert_allclose(k, config.hold_stiffness)


def test_the_link_impairment_loses_bursts_and_random_packets_and_delays_the_rest():
    from grinding.hardware.simulated_krc import LinkImpairment

    link = LinkImpairment(burst_length=10, burst_every=100, jitter_s=0.0005, seed=1)
    kept = [link(k, None) for k in range(300)]
    assert [k for k, ok in enumerate(kept) if not ok] == [*range(100, 110), *range(200, 210)]
    assert link.dropped == 20 and link.delay.count == 280 and link.delay.max_s > 0
    lossy = LinkImpairment(loss=0.05, seed=2)
    lost = sum(not lossy(k, None) for k in range(20000))
    assert 850 < lost < 1150 and lossy.delay.count == 0  # 5 %, no jitter asked
    with pytest.raises(ValueError, match="burst_every"):
        LinkImpairment(burst_length=10, burst_every=10)


def test_the_bridge_process_refuses_an_in_process_bus(capsys):
    from grinding.apps.fri_bridge import main

    assert main(["--scenario-name", "Short"]) == 2
    assert "'memq://null' stays inside this process" in capsys.readouterr().err
    assert main(["--lcm-url", "memq://", "--set", "hardware.fri_cycle_s=5"]) == 2
    assert "hardware.fri_cycle_s" in capsys.readouterr().err


# ---------------------------------------------------------------------------
# Only the KRC is heard (UDP on 127.0.0.0/8).


def _socket(host):
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((host, 0))
    sock.settimeout(0.3)
    return sock


def _ask(sock, address, seq):
    sock.sendto(Measurement(seq), address)
    try:
        return fri.DecodeCommand(sock.recv(4096))
    except TimeoutError:
        return None


@pytest.fixture
def udp_bridge(config):
    """A bridge on 127.0.0.1 that expects the KRC at 127.0.0.1, and a controller."""
    lcm = DrakeLcm("memq://")
    core = FriBridgeCore(config, lcm)
    ScriptedController(lcm, config)
    udp = FriBridgeUdp(core, "127.0.0.1", 0)
    stop = threading.Event()
    thread = threading.Thread(target=udp.Serve, args=(stop,), daemon=True)
    thread.start()
    yield core, udp.address
    stop.set()
    thread.join(timeout=5)
    udp.Close()


def test_a_stranger_gets_no_reply_and_is_counted_the_krc_is_answered(udp_bridge):
    core, address = udp_bridge
    stranger, krc = _socket("127.0.0.2"), _socket("127.0.0.1")
    try:
        assert _ask(stranger, address, 1) is None  # well formed, from 127.0.0.2
        assert core.stats.strangers == 1 and core.stats.packets == 0
        name = f"127.0.0.2:{stranger.getsockname()[1]}"
        assert core.stats.strangers_by_source == {name: 1}
        reply = _ask(krc, address, 2)
        assert reply is not None and int(reply["head"]["refl_seq"]) == 2
        assert core.krc_port == krc.getsockname()[1]
        # Once its port is seen, another port of the KRC's address is a stranger too.
        other = _socket("127.0.0.1")
        assert _ask(other, address, 3) is None
        assert core.stats.strangers == 2 and core.stats.packets == 1
        other.close()
        assert _ask(krc, address, 4) is not None  # still answered
        assert core.stats.replies == 2
    finally:
        stranger.close()
        krc.close()


def test_garbage_datagrams_of_any_size_are_not_answered_and_do_not_stop_the_bridge(udp_bridge):
    core, address = udp_bridge
    krc = _socket("127.0.0.1")
    try:
        rng = np.random.default_rng(3)
        for size in (0, 1, fri.MSR_SIZE - 1, fri.MSR_SIZE + 1, 4096, 65507):
            krc.sendto(rng.integers(0, 256, size, dtype=np.uint8).tobytes(), address)
            with pytest.raises(TimeoutError):
                krc.recv(4096)
        assert core.stats.malformed == 6 and core.stats.replies == 0
        assert _ask(krc, address, 1) is not None  # the bridge still serves
    finally:
        krc.close()


def test_strangers_are_counted_by_source_in_bounded_memory_and_logged_sparingly(config, caplog):
    from grinding.hardware.fri_bridge import MAX_SOURCES, OTHER_SOURCES

    core = FriBridgeCore(config, DrakeLcm("memq://"))
    data = Measurement(1)
    with caplog.at_level("WARNING", logger="grinding.hardware.fri_bridge"):
        for _ in range(100):
            assert core.OnMeasurement(data, ("127.0.0.9", 5000)) is None
    assert core.stats.strangers_by_source == {"127.0.0.9:5000": 100}
    # The 1st, 10th and 100th packet from that source are logged.
    assert len([r for r in caplog.records if "127.0.0.9:5000" in r.message]) == 3
    for port in range(2 * MAX_SOURCES):
        core.OnMeasurement(data, ("10.0.0.1", port))
    assert len(core.stats.strangers_by_source) == MAX_SOURCES + 1
    assert core.stats.strangers_by_source[OTHER_SOURCES] == MAX_SOURCES + 1
    assert core.stats.strangers == 100 + 2 * MAX_SOURCES and core.stats.replies == 0


# ---------------------------------------------------------------------------
# One controller at a time; a restarted KRC.


def test_a_second_command_source_latches_a_hold(config):
    rig = Rig(config)
    for _ in range(5):
        rig.cycle()
    assert rig.core.state == BridgeState.ARMED
    # A second controller, started later: its utimes restart from 0.
    rig.lcm.Publish(config.command_channel, MakeCommand(2000, Q0, np.zeros(7)).encode())
    reply = rig.cycle()
    assert rig.core.state == BridgeState.HOLD
    assert rig.core.hold_reason.startswith("a second command source on LWR_COMMAND")
    assert IsHold(reply, config, np.float32(Q0))
    assert rig.core.stats.out_of_order_commands == 1 and rig.core.stats.holds == 1
    assert any(e.startswith("hold: a second command source") for _, e in rig.core.events)
    for _ in range(3):  # latched: the first controller alone does not release it
        assert IsHold(rig.cycle(), config, np.float32(Q0))


def test_a_second_source_holds_even_before_arming_and_a_rearm_follows_the_new_one(config):
    rig = Rig(config)
    rig.controller.enabled = False
    rig.lcm.Publish(config.command_channel, MakeCommand(10**6, Q0, np.zeros(7)).encode())
    rig.cycle(quality=fri.QUALITY_BAD)  # not ready to arm
    rig.lcm.Publish(config.command_channel, MakeCommand(10, Q0, np.zeros(7)).encode())
    rig.cycle(quality=fri.QUALITY_BAD)
    assert rig.core.state == BridgeState.HOLD and "second command source" in rig.core.hold_reason
    # Re-armed, the bridge follows the next stream from its first command.
    assert rig.core.Rearm()
    rig.controller.enabled = True
    reply = rig.cycle()
    assert rig.core.state == BridgeState.ARMED
    assert not IsHold(reply, config, np.float32(Q0))


def test_a_krc_whose_counter_restarts_is_followed_after_max_missed_cycles(config):
    rig = Rig(config)
    for _ in range(5):
        rig.cycle()
    rig.seq = 0  # the KRC reopened FRI: its counter starts again
    for _ in range(N - 1):
        assert rig.cycle() is None  # older than the last: a late duplicate, so far
    reply = rig.cycle()  # the N-th in sequence: a restart
    assert reply is not None and rig.core.stats.resyncs == 1
    assert rig.core.state == BridgeState.HOLD and "counter restarted" in rig.core.hold_reason
    assert rig.cycle() is not None  # followed from then on


def test_a_quality_that_is_no_quality_does_not_arm(config):
    rig = Rig(config)
    for _ in range(3):
        rig.cycle(quality=7)
    assert rig.core.state == BridgeState.WAITING
    rig.cycle()
    assert rig.core.state == BridgeState.ARMED
    rig.cycle(quality=7)
    assert rig.core.state == BridgeState.HOLD and "no quality" in rig.core.hold_reason


def test_a_position_beyond_the_arms_range_is_neither_published_nor_held(config):
    rig = Rig(config)
    rig.cycle()
    statuses = len(rig.controller.statuses)
    q = Q0.copy()
    q[3] = 1e30  # finite, impossible
    reply = rig.cycle(q=q)
    assert len(rig.controller.statuses) == statuses  # not published
    assert rig.core.state == BridgeState.HOLD and "beyond the arm's range" in rig.core.hold_reason
    assert IsHold(reply, config, np.float32(Q0))  # held at the last plausible position


# ---------------------------------------------------------------------------
# The process: who it listens to, and the commissioning check.


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_commissioning_check_holds_and_reports_the_link(capsys):
    from grinding.apps.fri_bridge import main

    port = _free_port()
    result = {}

    def krc():
        sock, stranger = _socket("127.0.0.1"), _socket("127.0.0.3")
        sock.settimeout(0.05)
        replies = []
        for k in range(1, 400):
            if len(replies) >= 40:
                break
            reply = _ask(sock, ("127.0.0.1", port), k)
            if reply is not None:
                replies.append(reply)
                if len(replies) % 10 == 0:
                    stranger.sendto(Measurement(k), ("127.0.0.1", port))
        result["replies"] = replies
        sock.close()
        stranger.close()

    thread = threading.Thread(target=krc, daemon=True)
    thread.start()
    code = main(["--scenario-name", "Short", "--check", "1.5", "--port", str(port)])
    thread.join(timeout=5)
    out = capsys.readouterr().out
    assert code == 0
    replies = result["replies"]
    assert len(replies) == 40
    for reply in replies:  # a hold: the measured position, zero additive torque
        np.testing.assert_allclose(reply["cmd"]["q"], np.float32(Q0))
        assert np.all(reply["cmd"]["tau_add"] == 0)
        assert int(reply["krl"]["int"][0]) == BridgeState.WAITING
    assert "the KRC at 127.0.0.1" in out and "FRI quality           PERFECT 100.0 %" in out
    assert "strangers dropped     4" in out and "127.0.0.3:" in out
    # Every packet the bridge heard from the KRC is answered: 40, or one more when an answer
    # came after the KRC's 50 ms wait and it asked again.
    heard = int(re.search(r"packets from the KRC\s+(\d+)", out).group(1))
    assert "reply latency" in out and f"replies {heard}" in out and heard in (40, 41), out


def test_the_check_without_the_krc_exits_1(capsys):
    from grinding.apps.fri_bridge import main

    assert main(["--scenario-name", "Short", "--check", "0.1", "--port", str(_free_port())]) == 1
    assert "no measurement packet from the KRC at 127.0.0.1" in capsys.readouterr().err


@pytest.mark.parametrize("argv,message", [
    (["--host", "bridge.local"], "--host: must be an IPv4 address"),
    (["--krc-address", "0.0.0.0"], "--krc-address: must name one host"),
    (["--krc-address", "192.168.0.20", "--lcm-url", "memq://"],
     "192.168.0.20 cannot reach a bridge listening on 127.0.0.1"),
    (["--lcm-url", "udpm://239.255.76.67:7667?ttl=1"],
     "'hardware.lcm_url': multicast TTL 1 puts the bus"),
    (["--check", "-1"], "--check must be a time > 0"),
    (["--check", "nan"], "--check must be a time > 0"),
])
def test_the_bridge_refuses_bad_addresses_in_one_line(capsys, argv, message):
    from grinding.apps.fri_bridge import main

    assert main(["--scenario-name", "Short", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


# ---------------------------------------------------------------------------
# The review's attacks, and the answer by a deadline.


def _hold_q(reply):
    return reply["cmd"]["q"].astype(float)


def test_the_hold_follows_a_move_in_monitor_mode_and_holds_where_it_ended(config):
    # Bridge up, friOpen, a KRL move in monitor mode, friStart: the hold is where
    # the arm is at friStart, not where it was at friOpen.
    rig = Rig(config)
    rig.controller.enabled = False  # no controller yet
    q = Q0.copy()
    rig.cycle(q=q, state=fri.STATE_MON)
    for _ in range(334):  # joint 1 from 0.11 to 1.11 rad at 1.5 rad/s (its limit 1.92)
        q = q + np.array([0.003, 0, 0, 0, 0, 0, 0])
        rig.cycle(q=q, state=fri.STATE_MON)
    assert q[0] == pytest.approx(Q0[0] + 1.002)
    reply = rig.cycle(q=q)  # friStart: command mode
    assert rig.core.state == BridgeState.WAITING and rig.core.stats.refused == 0
    assert IsHold(reply, config, np.float32(q))
    # While waiting it follows every measurement.
    q2 = q + np.array([0, 0.002, 0, 0, 0, 0, 0])
    assert IsHold(rig.cycle(q=q2), config, np.float32(q2))


def test_a_latched_hold_freezes_in_command_mode_and_follows_the_arm_outside_it(config):
    rig, _ = _run_fault(config, "controller stops publishing")
    held = _hold_q(rig.replies[-1])
    drifted = Q0 + np.array([0.004, 0, 0, 0, 0, 0, 0])  # pushed: the hold does not follow
    assert IsHold(rig.cycle(q=drifted), config, held)
    # The KRC leaves command mode (FRI stopped), KRL moves the arm, FRI starts again:
    # the hold is where the arm is then, not where it latched.
    q = drifted.copy()
    for _ in range(100):
        q = q + np.array([0, 0, 0, 0.003, 0, 0, 0])
        rig.cycle(q=q, state=fri.STATE_MON)
    reply = rig.cycle(q=q)
    assert rig.core.state == BridgeState.HOLD and IsHold(reply, config, np.float32(q))


def test_the_hold_pose_is_clipped_to_the_soft_limits(config):
    rig = Rig(config)
    rig.controller.enabled = False
    q = Q0.copy()
    q[1] = config.q_max[1] + math.radians(4.0)  # 4 deg past the hard limit, still believed
    reply = rig.cycle(q=q)
    assert rig.core.state == BridgeState.WAITING and len(rig.controller.statuses) == 1
    expected = q.copy()
    expected[1] = config.q_upper[1]
    assert IsHold(reply, config, np.float32(expected))


@pytest.mark.parametrize("quality", [fri.QUALITY_BAD, fri.QUALITY_PERFECT])
def test_a_forged_jump_is_refused_and_never_becomes_the_hold(config, quality):
    rig = Rig(config)
    for _ in range(10):
        rig.cycle()
    statuses = len(rig.controller.statuses)
    forged = Q0 + np.array([0, 0.2, 0, 0, 0, 0, 0])  # 11 deg in one 2 ms cycle
    reply = rig.cycle(q=forged, quality=quality)
    assert rig.core.state == BridgeState.HOLD and rig.core.stats.refused == 1
    assert len(rig.controller.statuses) == statuses  # not published
    assert IsHold(reply, config, np.float32(Q0))  # at the last plausible pose
    if quality == fri.QUALITY_PERFECT:
        assert "joint 2 jumped +11.46 deg in 2 ms" in rig.core.hold_reason
    for _ in range(5):  # the genuine packets after it are believed, the hold stays
        assert IsHold(rig.cycle(), config, np.float32(Q0))
    assert rig.core.stats.refused == 1 and len(rig.controller.statuses) == statuses + 5


def test_the_allowed_jump_grows_with_the_time_since_the_last_usable_packet(config):
    rig = Rig(config)
    rig.controller.enabled = False
    rig.cycle()
    moved = Q0 + np.array([0.05, 0, 0, 0, 0, 0, 0])  # 0.05 rad: 26 ms at the velocity limit
    rig.cycle(q=moved, seq_step=20, dt=20 * CYCLE)  # 19 packets lost, 40 ms
    assert rig.core.stats.refused == 0
    rig.cycle(q=moved + np.array([0.05, 0, 0, 0, 0, 0, 0]))  # the same in 2 ms: refused
    assert rig.core.stats.refused == 1


def test_a_stranger_answering_with_utime_plus_one_is_dropped_and_holds(config):
    rig = Rig(config)
    for _ in range(5):
        rig.cycle()
    assert rig.core.state == BridgeState.ARMED
    last = rig.controller.statuses[-1].utime
    rig.lcm.Publish(config.command_channel,
                    MakeCommand(last + 1, Q0 + 0.3, np.full(7, 20.0)).encode())
    reply = rig.cycle()
    assert rig.core.state == BridgeState.HOLD
    assert f"a command of utime {last + 1} on LWR_COMMAND names no status" in \
        rig.core.hold_reason
    assert rig.core.stats.unanswered_commands == 1
    assert IsHold(reply, config, np.float32(Q0))  # never the stranger's setpoint


def test_before_arming_a_stranger_is_dropped_and_never_arms_the_bridge(config):
    rig = Rig(config)
    rig.controller.enabled = False
    for k in range(3):
        rig.lcm.Publish(config.command_channel,
                        MakeCommand(2000 * k + 1, Q0, np.zeros(7)).encode())
        rig.cycle()
    assert rig.core.state == BridgeState.WAITING
    assert rig.core.stats.unanswered_commands == 3 and rig.core.stats.holds == 0


def test_a_hold_request_latches_the_hold_at_once(config):
    from grinding.hardware.lcm_messages import MakeHoldRequest

    rig = Rig(config)
    for _ in range(5):
        rig.cycle()
    rig.lcm.Publish(config.command_channel, MakeHoldRequest(8000).encode())
    reply = rig.cycle()
    assert rig.core.state == BridgeState.HOLD and "asked for a hold" in rig.core.hold_reason
    assert rig.core.stats.hold_requests == 1 and IsHold(reply, config, np.float32(Q0))


def test_malformed_packets_from_the_krc_are_logged_sparingly(config, caplog):
    core = FriBridgeCore(config, DrakeLcm("memq://"))
    with caplog.at_level("WARNING", logger="grinding.hardware.fri_bridge"):
        for _ in range(300):
            assert core.OnMeasurement(b"\x01" * 30) is None
    lines = [r.message for r in caplog.records if "ignored a packet" in r.message]
    assert len(lines) == 3 and "(100 of these so far)" in lines[-1]
    assert core.stats.malformed == 300


class DelayedBus:
    """An in-process bus whose controller answers each status ``latency_s`` after it
    (on the core's clock): a controller in another process."""

    def __init__(self, config, latency_s, clock):
        self.config, self.latency_s, self.clock = config, latency_s, clock
        self._handlers, self._pending = {}, []

    def Subscribe(self, channel, handler):
        self._handlers.setdefault(channel, []).append(handler)

    def Publish(self, channel, data):
        if channel == self.config.status_channel and self.latency_s is not None:
            msg = lcmt_iiwa_status.decode(data)
            cmd = MakeCommand(msg.utime, np.array(msg.joint_position_measured), np.zeros(7))
            self._pending.append((self.clock.t + self.latency_s, cmd.encode()))

    def HandleSubscriptions(self, timeout_millis):
        due = [d for t, d in self._pending if t <= self.clock.t]
        self._pending = [(t, d) for t, d in self._pending if t > self.clock.t]
        for data in due:
            for handler in self._handlers.get(self.config.command_channel, []):
                handler(data)
        return len(due)


class TickingClock:
    """A clock that advances ``step`` seconds at each reading (a core that polls)."""

    def __init__(self, step):
        self.t, self.step = 0.0, step

    def __call__(self):
        self.t += self.step
        return self.t


def test_the_bridge_waits_for_the_command_until_its_deadline_and_never_past_it(scenario):
    config = BridgeConfig.FromScenario(scenario)  # the deadline: 0.2 cycles (0.4 ms)
    assert config.command_wait_s == pytest.approx(0.2 * CYCLE)
    clock = TickingClock(20e-6)
    # Each answer 0.1 ms after the next packet: within the deadline of 0.4 ms.
    bus = DelayedBus(config, latency_s=CYCLE + 1e-4, clock=clock)
    core = FriBridgeCore(config, bus, clock=clock)
    for seq in range(1, 6):
        clock.t = t_rx = (seq - 1) * CYCLE
        assert core.OnMeasurement(Measurement(seq)) is not None
        assert clock.t - t_rx < config.command_wait_s + 1e-4
    assert core.state == BridgeState.ARMED and core.stats.stale == 0
    assert core.stats.waited == 5  # each answer came during its wait, by the deadline
    # A controller that stops answering (after its answer to status 5): each reply
    # at the deadline, from the freshest command (stale), until that command is
    # max_missed_cycles cycles old: a hold.
    bus.latency_s = None
    stale, states = [], []
    for seq in range(6, 6 + N):
        clock.t = t_rx = (seq - 1) * CYCLE
        reply = fri.DecodeCommand(core.OnMeasurement(Measurement(seq)))
        waited = clock.t - t_rx
        assert waited < config.command_wait_s + 1e-4  # never past the deadline
        assert seq == 6 or waited >= config.command_wait_s  # (status 5's answer came)
        stale.append(core.stats.stale)
        states.append(core.state)
        if core.state == BridgeState.ARMED:  # the last answered status's setpoint
            np.testing.assert_allclose(reply["cmd"]["q"], np.float32(Q0), atol=1e-6)
    assert stale == [0, 1, 2, 3, 3] and states[-1] == BridgeState.HOLD
    assert "no fresh command for 5 cycles" in core.hold_reason


def test_a_controller_one_cycle_behind_is_fresh_two_behind_is_stale(config):
    lcm = DrakeLcm("memq://")
    clock = Clock()
    core = FriBridgeCore(config, lcm, clock=clock)
    backlog: list = []

    def answer_later(data, lag):
        backlog.append(lcmt_iiwa_status.decode(data))
        if len(backlog) > lag:
            msg = backlog.pop(0)
            lcm.Publish(config.command_channel, MakeCommand(
                msg.utime, np.array(msg.joint_position_measured), np.zeros(7)).encode())

    lag = {"cycles": 1}
    lcm.Subscribe(config.status_channel, lambda d: answer_later(d, lag["cycles"]))
    for seq in range(1, 30):
        clock.t += CYCLE
        core.OnMeasurement(Measurement(seq))
    assert core.state == BridgeState.ARMED and core.stats.stale == 0
    lag["cycles"] = 2  # from now on each command answers a status two cycles old
    for seq in range(30, 40):
        clock.t += CYCLE
        core.OnMeasurement(Measurement(seq))
    assert core.state == BridgeState.ARMED and core.stats.stale >= 8


# ---------------------------------------------------------------------------
# The free-running KRC's link rating and deadlines.


def test_the_quality_model_rates_the_miss_rate_of_the_last_100_cycles():
    from grinding.hardware.simulated_krc import QualityFromMissRate

    assert QualityFromMissRate(0.0) == fri.QUALITY_PERFECT
    assert QualityFromMissRate(0.01) == QualityFromMissRate(0.10) == fri.QUALITY_OK
    assert QualityFromMissRate(0.11) == QualityFromMissRate(0.20) == fri.QUALITY_BAD
    assert QualityFromMissRate(0.21) == fri.QUALITY_UNACCEPTABLE
    # 1 % of the packets lost at random: a window of 100 cycles holds more than 10
    # misses in about one window of 10^8, so the link stays OK (the bridge commands).
    rng = np.random.default_rng(5)
    lost = rng.random(200_000) < 0.01
    windows = np.lib.stride_tricks.sliding_window_view(lost, 100).sum(axis=1)
    assert windows.max() <= 10 and QualityFromMissRate(windows.max() / 100) == fri.QUALITY_OK


class _Responder:
    """A remote on 127.0.0.1 that answers the KRC's packets: at once, except those it
    skips (no answer) and those it holds back until after the next packet (late)."""

    def __init__(self, skip, late):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.5)
        self.address = self.sock.getsockname()
        self.skip, self.late = skip, late
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._Serve, daemon=True)
        self.thread.start()

    def _Serve(self):
        held = None
        while not self.stop.is_set():
            try:
                data, source = self.sock.recvfrom(4096)
            except TimeoutError:
                continue
            seq = int(fri.DecodeMeasurement(data)["head"]["send_seq"])
            reply = fri.NewCommand()
            reply["head"]["refl_seq"] = seq
            reply["cmd"]["flags"] = fri.CMD_JOINT_IMPEDANCE
            reply["cmd"]["q"] = Q0
            reply["cmd"]["stiffness"] = 1000.0
            if held is not None:
                self.sock.sendto(held, source)  # the previous answer, a cycle late
                held = None
            if seq in self.skip:
                continue
            if seq in self.late:
                held = fri.Encode(reply)
                continue
            self.sock.sendto(fri.Encode(reply), source)

    def Close(self):
        self.stop.set()
        self.thread.join(timeout=2)
        self.sock.close()


def test_the_free_running_krc_counts_a_missing_or_late_answer_as_a_miss(scenario):
    # Counts, not times: the KRC's own deadline is one cycle after each send; an
    # answer held back until the next packet arrives after it. (A machine too
    # busy to answer in time can only add misses.)
    skip, late = set(range(20, 25)), {50, 70}
    remote = _Responder(skip, late)
    krc = SimulatedKrc(scenario, remote.address, MakeGrindingStation(scenario),
                       lambda st, c: InitializeContext(st, c, scenario))
    try:
        krc.RunFree(0.2)  # 100 cycles
    finally:
        krc.Close()
        remote.Close()
    assert krc.cycles == 100
    assert krc.misses >= len(skip) + len(late) and krc.late >= len(late)
    assert krc.round_trip.count >= krc.cycles - krc.misses  # every answer in time is timed
    assert krc.quality_counts["OK"] + krc.quality_counts["BAD"] > 0  # rated on the misses
    assert sum(krc.quality_counts.values()) == krc.cycles


def test_the_bridges_help_gives_the_start_order_with_the_hold_at_each_step(capsys):
    from grinding.apps.fri_bridge import main

    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    steps = ["friOpen", "start pose", "friStart", "start the controller", "SIGUSR1", "friStop"]
    positions = [out.index(step) for step in steps]
    assert positions == sorted(positions)  # in the order a commissioning engineer follows
    assert "hold pose follows" in out and "$FRI_FRM_INT[1]" in out and "frozen" in out


def test_the_commissioning_check_holds_where_the_arm_is_as_it_moves(config):
    """--check's core: no controller, no wait; the hold pose follows every measurement."""
    rig = Rig(config)
    rig.controller.enabled = False
    q = Q0.copy()
    for _ in range(50):
        q = q + np.array([0, 0, 0, 0, 0.002, 0, 0])
        reply = rig.cycle(q=q)
        assert IsHold(reply, config, np.float32(q))
    assert rig.core.state == BridgeState.WAITING and rig.core.hold_pose == \
        pytest.approx(np.float32(q).astype(float).tolist())
