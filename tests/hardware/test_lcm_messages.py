"""The LCM messages' encoding and decoding (grinding.hardware.lcm_messages)."""

import numpy as np
from drake import lcmt_iiwa_status

from grinding.hardware.lcm_messages import (
    STATUS_MEASUREMENTS,
    EncodeStatus,
    MakeStatus,
    StatusMeasurements,
    StatusProblem,
)


def _arrays():
    rng = np.random.default_rng(4)
    return [rng.normal(size=7) for _ in range(7)]


def test_the_fast_encoding_is_lcms_own():
    arrays = _arrays()
    assert EncodeStatus(1234, *arrays) == MakeStatus(1234, *arrays).encode()


def test_the_measurements_are_the_named_fields_of_the_message():
    q, v, q_cmd, q_ipo, tau, tau_cmd, tau_ext = _arrays()
    data = MakeStatus(8000, q, v, q_cmd, q_ipo, tau, tau_cmd, tau_ext).encode()
    msg = lcmt_iiwa_status.decode(data)
    got = StatusMeasurements(data)
    assert got.shape == (sum(size for _, size in STATUS_MEASUREMENTS),)
    expected = np.concatenate([getattr(msg, name) for name, _ in STATUS_MEASUREMENTS])
    np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(got[:7], q)
    np.testing.assert_array_equal(got[21:], tau_ext)


def test_a_status_not_of_seven_joints_reads_nan():
    msg = lcmt_iiwa_status()
    msg.utime, msg.num_joints = 5, 6
    for name in ("joint_position_measured", "joint_velocity_estimated",
                 "joint_position_commanded", "joint_position_ipo", "joint_torque_measured",
                 "joint_torque_commanded", "joint_torque_external"):
        setattr(msg, name, [0.0] * 6)
    data = msg.encode()
    assert StatusProblem(data) == (5, "a status of 6 joints, expected 7")
    assert np.all(np.isnan(StatusMeasurements(data)))
    assert np.all(np.isnan(StatusMeasurements(b"not a status")))
