"""Shared fixtures: scenarios for tests (short, quiet, camera off unless asked)."""

import math
import signal
import time

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from grinding.config import LoadScenario
from grinding.control.opspace import ArmKinematics
from grinding.hardware import fri_packets as fri
from grinding.model.cell_model import JointLimits, MakeArmModel
from grinding.model.kinematics import SolveToolOnWall
from grinding.model.reach import EXTRA_JOINT_MARGIN_DEG

# A suite started in the background (bash's `cmd &`, nohup) inherits SIGINT ignored, and
# so would every run a test starts (an ignored signal stays ignored across exec): the tests
# of Ctrl-C need it delivered. A handler here is reset to the default in each child.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

QUIET = ("camera.enabled=false", "ft_sensor.force_noise_std_N=0",
         "ft_sensor.torque_noise_std_Nm=0", "ft_sensor.vibration_force_N=[]")


def quiet_scenario(*overrides: str, name: str = "Paper"):
    """The named scenario without camera and sensor noise, plus ``overrides``."""
    return LoadScenario(name=name, overrides=list(QUIET) + list(overrides))


def contact_pose(scenario, p_P=None):
    """Joint positions with the disc flat on the wall at the first waypoint."""
    x, y = scenario.task.waypoints_m[0]
    q = SolveToolOnWall(scenario, [x, y, 0.0] if p_P is None else p_P)
    assert q is not None
    return q


def ElbowMarginBetweenEnds(path: list[str]) -> float:
    """A supervisor joint margin [deg] that a vertical stroke's ends respect and its middle not.

    ``path`` puts the disc on a stroke along y from (0, -0.2) to (0, 0.2) on
    a low, near wall, where the elbow (joint 4) folds most in the middle;
    that premise is asserted. Reachability checked at the waypoints alone
    would pass a scenario with this margin, along the stroke it must not.
    """
    base = LoadScenario(overrides=path)
    plant, h = MakeArmModel(base)
    upper = math.degrees(JointLimits(plant, h.arm)["position_upper"][3])
    ends = [SolveToolOnWall(base, [0.0, y, 0.0]) for y in (-0.2, 0.2)]
    middle = SolveToolOnWall(base, [0.0, 0.0, 0.0])
    q4_ends = max(math.degrees(q[3]) for q in ends)
    q4_middle = math.degrees(middle[3])
    assert q4_middle > q4_ends + 2.0  # the premise: the elbow bends most in the middle
    return upper - 0.5 * (q4_ends + q4_middle) - EXTRA_JOINT_MARGIN_DEG


def SixJointStatus(utime: int) -> bytes:
    """An encoded ``lcmt_iiwa_status`` of 6 joints (zeros): a malformed status for the arm."""
    from drake import lcmt_iiwa_status

    msg = lcmt_iiwa_status()
    msg.utime, msg.num_joints = utime, 6
    for name in ("joint_position_measured", "joint_velocity_estimated",
                 "joint_position_commanded", "joint_position_ipo", "joint_torque_measured",
                 "joint_torque_commanded", "joint_torque_external"):
        setattr(msg, name, [0.0] * 6)
    return msg.encode()


def MeasurementPacket(seq, q, quality=fri.QUALITY_PERFECT, state=fri.STATE_CMD, ft=None):
    """A healthy FRI measurement packet (a record) from a KRC in joint impedance, drives on:
    measured and commanded position ``q``, F/T (fx fy fz tx ty tz) in the KRL reals."""
    p = fri.NewMeasurement()
    p["head"]["send_seq"] = seq & 0xFFFF
    p["intf"]["state"] = state
    p["intf"]["quality"] = quality
    p["robot"]["power"] = fri.ALL_DRIVES_ON
    p["robot"]["control"] = fri.CTRL_JNT_IMP
    p["data"]["q_msr"] = q
    p["data"]["q_cmd"] = q
    p["data"]["tau_msr"] = np.arange(7.0)
    p["data"]["tau_ext"] = -np.arange(7.0)
    p["krl"]["real"][:6] = [1.0, 2.0, -60.0, 0.1, 0.2, 0.3] if ft is None else ft
    return p


def WaitFor(condition, what: str, timeout_s: float = 600.0, poll_s: float = 0.05):
    """Polls ``condition()`` until it is true (and returns its value); fails after ``timeout_s``.

    For tests that watch other processes: the bound is generous and only
    ends a test that would hang; no test asserts how long anything took.
    """
    deadline = time.monotonic() + timeout_s
    while not (value := condition()):
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(poll_s)
    return value


def Alive(pid: int) -> bool:
    """Whether the process runs (a zombie, ended but not yet reaped, counts as ended)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def ParentPid(pid: int) -> int:
    """The parent's process id of a running process (from /proc)."""
    with open(f"/proc/{pid}/stat") as f:
        return int(f.read().rsplit(")", 1)[1].split()[1])


@pytest.fixture
def rng():
    return np.random.default_rng(0)


def WithArmKinematics(model, dut):
    """``dut`` (a block with a ``dynamics`` input) fed by ArmKinematics of q and v.

    The diagram's inputs are q, v and dut's other inputs, its outputs dut's:
    the block evaluated on the arm's dynamics as the controller computes them.
    """
    builder = DiagramBuilder()
    kin = builder.AddNamedSystem("kinematics", ArmKinematics(model))
    block = builder.AddNamedSystem("dut", dut)
    builder.Connect(kin.GetOutputPort("dynamics"), block.GetInputPort("dynamics"))
    builder.ExportInput(kin.GetInputPort("q"), "q")
    builder.ExportInput(kin.GetInputPort("v"), "v")
    for i in range(block.num_input_ports()):
        port = block.get_input_port(i)
        if port.get_name() != "dynamics":
            builder.ExportInput(port, port.get_name())
    for i in range(block.num_output_ports()):
        builder.ExportOutput(block.get_output_port(i), block.get_output_port(i).get_name())
    return builder.Build()
