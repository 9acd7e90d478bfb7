"""Fuzzed inputs (hypothesis): the FRI decoder and the bridge on arbitrary bytes, the
scenario loader on arbitrary YAML and ``--set`` strings.

- The decoder raises FriPacketError or returns a packet, whatever the bytes.
- The bridge never raises; a datagram that does not decode is never answered;
  every reply is a joint-impedance command with finite values within the
  limits, and from a packet whose measured position is unusable (non-finite,
  beyond the arm's range) only a hold or the KRC's own setpoint mirrored.
- ``LoadScenario`` returns a scenario or raises ScenarioError with one line;
  ``grinding-sim`` exits 2 with one stderr line, or reaches the run.
"""

import dataclasses
import math

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import MeasurementPacket
from grinding.config import LoadScenario, ScenarioError
from grinding.hardware import fri_packets as fri
from grinding.hardware.fri_bridge import (
    BridgeConfig,
    BridgeState,
    FriBridgeCore,
    IsPlausiblePosition,
)
from grinding.hardware.lcm_messages import MakeCommand

SETTINGS = settings(max_examples=200, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])
Q0 = np.radians([6.49, -23.81, 0.0, 85.11, 19.33, 19.96, -108.24])


@pytest.fixture(scope="module")
def config():
    # In one process with its controller: no wait for a command (the fake clock stands still).
    return dataclasses.replace(BridgeConfig.FromScenario(LoadScenario(name="Short")),
                               command_wait_s=0.0)


class PythonBus:
    """An in-process LCM bus in pure Python (a DrakeLcm per example would leak its
    file descriptors: the bridge's handlers and the bus hold each other)."""

    def __init__(self):
        self._handlers: dict[str, list] = {}
        self._queue: list[tuple[str, bytes]] = []

    def Subscribe(self, channel, handler):
        self._handlers.setdefault(channel, []).append(handler)

    def Publish(self, channel, data):
        self._queue.append((channel, bytes(data)))

    def HandleSubscriptions(self, timeout_millis):
        handled = 0
        while self._queue:
            channel, data = self._queue.pop(0)
            for handler in self._handlers.get(channel, []):
                handler(data)
            handled += 1
        return handled


class Armed:
    """A bridge armed by ten healthy packets and a controller answering each status."""

    def __init__(self, config):
        self.config = config
        self.lcm = PythonBus()
        self.t = 0.0
        self.core = FriBridgeCore(config, self.lcm, clock=lambda: self.t)
        self.lcm.Subscribe(config.status_channel, self._answer)
        self.seq = 0
        for _ in range(10):
            self.Send(fri.Encode(self.Next()))
        assert self.core.state == BridgeState.ARMED

    def _answer(self, data):
        from drake import lcmt_iiwa_status

        msg = lcmt_iiwa_status.decode(data)
        self.lcm.Publish(self.config.command_channel, MakeCommand(
            msg.utime, np.array(msg.joint_position_measured) + 0.01, np.full(7, 0.5)).encode())

    def Next(self) -> np.ndarray:
        self.seq += 1
        return MeasurementPacket(self.seq, Q0)

    def Send(self, data: bytes):
        self.t += self.config.cycle_s
        return self.core.OnMeasurement(data)


def CheckReply(reply: bytes | None, config, measurement: np.ndarray | None) -> None:
    """Every reply is sane; from an unusable measured position, a hold or a mirror only."""
    if reply is None:
        return
    cmd = fri.DecodeCommand(reply)["cmd"]
    assert int(cmd["flags"]) == fri.CMD_JOINT_IMPEDANCE
    for name in ("q", "tau_add", "stiffness", "damping"):
        assert np.all(np.isfinite(cmd[name])), name
    q, tau = cmd["q"].astype(float), cmd["tau_add"].astype(float)
    assert IsPlausiblePosition(q, config)
    assert np.all(np.abs(tau) <= config.tau_max + 1e-4)
    hold = np.allclose(cmd["stiffness"], config.hold_stiffness)
    assert hold or np.allclose(cmd["stiffness"], config.stiffness)
    if hold:
        assert np.all(tau == 0)
    if measurement is not None:
        with np.errstate(all="ignore"):
            q_msr = measurement["data"]["q_msr"].astype(float)
        if not IsPlausiblePosition(q_msr, config):
            assert hold, "a command forwarded from a packet whose position is unusable"


def SendAndCheck(rig: Armed, data: bytes) -> None:
    """Sends ``data`` to the armed bridge: no answer if it does not decode, else a sane one."""
    try:
        packet = fri.DecodeMeasurement(data)
    except fri.FriPacketError:
        packet = None
    reply = rig.Send(data)
    if packet is None:
        assert reply is None
    CheckReply(reply, rig.config, packet)


@SETTINGS
@given(st.binary(max_size=2 * fri.MSR_SIZE))
def test_the_decoder_refuses_or_parses_arbitrary_bytes(data):
    for decode in (fri.DecodeMeasurement, fri.DecodeCommand):
        try:
            p = decode(data)
        except fri.FriPacketError:
            continue
        assert len(data) in (fri.MSR_SIZE, fri.CMD_SIZE)
        assert fri.Encode(p) == data  # nothing lost or reordered


@SETTINGS
@given(st.binary(min_size=fri.MSR_SIZE - 8, max_size=fri.MSR_SIZE + 8))
def test_the_bridge_never_raises_and_never_answers_what_does_not_decode(config, data):
    rig = Armed(config)
    SendAndCheck(rig, data)
    # A healthy packet after it is answered (the bridge is not stuck).
    CheckReply(rig.Send(fri.Encode(rig.Next())), config, None)


@SETTINGS
@given(st.binary(min_size=fri.MSR_SIZE - fri.HEADER_DTYPE.itemsize,
                 max_size=fri.MSR_SIZE - fri.HEADER_DTYPE.itemsize),
       st.integers(1, 3))
def test_arbitrary_packet_bodies_behind_a_valid_header(config, body, seq_step):
    """Everything after a well-formed header is garbage: the checks see it all."""
    rig = Armed(config)
    rig.seq += seq_step
    head = MeasurementPacket(rig.seq, Q0)
    data = fri.Encode(head)[:fri.HEADER_DTYPE.itemsize] + body
    packet = fri.DecodeMeasurement(data)
    reply = rig.Send(data)
    CheckReply(reply, config, packet)


@SETTINGS
@given(st.lists(st.integers(0, 8 * fri.MSR_SIZE - 1), min_size=1, max_size=8),
       st.integers(-40, 40))
def test_bit_flipped_and_resized_packets(config, bits, resize):
    rig = Armed(config)
    raw = bytearray(fri.Encode(rig.Next()))
    for bit in bits:
        raw[bit // 8] ^= 1 << (bit % 8)
    if resize < 0:
        raw = raw[:resize]  # truncated
    elif resize > 0:
        raw += bytes(resize)  # oversized
    SendAndCheck(rig, bytes(raw))


def _is_one_line_scenario_error(call) -> None:
    try:
        call()
    except ScenarioError as e:
        text = str(e)
        assert text and "\n" not in text and "Traceback" not in text, text


yaml_scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-10**30, 10**30),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12))
yaml_values = st.recursive(
    yaml_scalars, lambda children: st.one_of(
        st.lists(children, max_size=4),
        st.dictionaries(st.sampled_from(
            ["task", "force_N", "waypoints_m", "gains", "K_Pr", "hardware", "krc_address",
             "fri_cycle_s", "plant", "time_step", "robot", "initial_q_deg", "camera", "x", "1"]),
            children, max_size=4)), max_leaves=12)


@SETTINGS
@given(yaml_values)
def test_the_loader_on_arbitrary_yaml_structures(value):
    _is_one_line_scenario_error(lambda: LoadScenario(text=yaml.safe_dump(value)))


@SETTINGS
@given(st.text(max_size=200))
def test_the_loader_on_arbitrary_text(text):
    _is_one_line_scenario_error(lambda: LoadScenario(text=text))


FIELDS = ["task.force_N", "task.waypoints_m", "gains.K_Pr", "gains.filter_samples",
          "hardware.krc_address", "hardware.bridge_host", "hardware.fri_port",
          "hardware.max_missed_cycles", "plant.time_step", "robot.initial_q_deg",
          "wall.size_m", "safety.max_force_ratio", "camera.width", "task"]


@st.composite
def set_strings(draw):
    key = draw(st.one_of(st.sampled_from(FIELDS), st.text(max_size=20)))
    value = draw(st.one_of(
        st.text(max_size=30), yaml_scalars.map(lambda v: yaml.safe_dump(v).strip()),
        st.sampled_from(["2001-02-30", "[[[[", "{a: 1}", "1e999", ".nan", "-.inf",
                         "!!python/object:os.system", "&a [*a]", "0x7fffffffffffffffff",
                         "[1, 2, 3, 4, 5, 6, 7]", "[[0, 0], [0.1, 0]]", "127.0.0.2"])))
    return draw(st.sampled_from([f"{key}={value}", key, f"{key}=", f"={value}"]))


class _ReachedTheRunError(Exception):
    pass


def _CheckSimRefusesOrRuns(monkeypatch, capsys, argv) -> None:
    """grinding-sim on ``argv`` exits 2 with one stderr line, or reaches the run."""
    import grinding.evaluation.run as run

    def reached(*args, **kwargs):
        raise _ReachedTheRunError

    monkeypatch.setattr(run, "RunScenario", reached)
    from grinding.apps.sim import main

    try:
        code = main(argv)
    except _ReachedTheRunError:
        return
    except SystemExit as e:  # argparse's own errors
        code = e.code
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("grinding-sim: error: "), err
    assert "Traceback" not in err


@settings(max_examples=120, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(set_strings(), min_size=1, max_size=3))
def test_grinding_sim_on_arbitrary_set_strings(monkeypatch, capsys, tmp_path, overrides):
    argv = ["--scenario-name", "Short", "--quiet", "--no-replay", "--out", str(tmp_path / "r")]
    for text in overrides:
        argv += ["--set", text]
    _CheckSimRefusesOrRuns(monkeypatch, capsys, argv)


def test_a_date_is_a_value_not_a_traceback():
    with pytest.raises(ScenarioError, match="task.force_N"):
        LoadScenario(overrides=["task.force_N=2001-02-30"])


def test_a_huge_integer_is_a_value_not_a_traceback():
    with pytest.raises(ScenarioError, match="hardware.max_missed_cycles"):
        LoadScenario(overrides=[f"hardware.max_missed_cycles={10**30}"])


def test_plausible_position_bounds(config):
    assert IsPlausiblePosition(Q0, config)
    q = Q0.copy()
    q[1] = config.q_max[1] + math.radians(10)
    assert not IsPlausiblePosition(q, config)
    q[1] = math.nan
    assert not IsPlausiblePosition(q, config)


@settings(max_examples=120, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.one_of(st.text(max_size=300), yaml_values.map(yaml.safe_dump),
                 st.dictionaries(st.one_of(st.text(max_size=8), st.integers()),
                                 yaml_values, max_size=3).map(yaml.safe_dump)),
       st.sampled_from(["Paper", "Short", "x", "1"]))
def test_grinding_sim_on_arbitrary_scenario_files(monkeypatch, capsys, tmp_path, text, name):
    path = tmp_path / "fuzzed.yaml"
    path.write_text(text)
    _CheckSimRefusesOrRuns(monkeypatch, capsys, [
        "--scenario", str(path), "--scenario-name", name, "--quiet", "--no-replay",
        "--out", str(tmp_path / "r")])
