"""grinding.hardware.lcm_messages: the project's signals as Drake's LCM messages."""

import cv2
import numpy as np
import pytest
from drake import lcmt_force_torque, lcmt_iiwa_command, lcmt_iiwa_status, lcmt_image

from conftest import SixJointStatus
from grinding.hardware.lcm_messages import (
    COMPRESSION_PNG,
    PIXEL_FORMAT_GRAY,
    STATUS_MEASUREMENTS,
    STATUS_SIZE,
    DecodeImageToRgba,
    EncodeRgbaImage,
    EncodeStatus,
    EncodeWrench,
    IsHoldRequest,
    MakeCommand,
    MakeHoldRequest,
    MakeStatus,
    StatusMeasurements,
    StatusProblem,
    WithUtime,
    WrenchFromLcm,
    WrenchIsWellFormed,
    WrenchToLcm,
)

WRENCH_S = np.array([0.1, 0.2, 0.3, 1.0, 2.0, -60.0])  # [tx ty tz fx fy fz]


def test_a_wrench_goes_out_as_fx_to_tz_and_comes_back_in_drakes_order():
    msg = WrenchToLcm(WRENCH_S, 1234)
    assert (msg.fx, msg.fz, msg.tx, msg.timestamp) == (1.0, -60.0, 0.1, 1234)
    decoded = lcmt_force_torque.decode(msg.encode())
    np.testing.assert_array_equal(WrenchFromLcm(decoded), WRENCH_S)


def test_the_precompiled_encodings_are_the_messages_own_bytes():
    vectors = [np.arange(7.0) + k for k in range(7)]
    assert EncodeStatus(42, *vectors) == MakeStatus(42, *vectors).encode()
    assert EncodeWrench(WRENCH_S, 42) == WrenchToLcm(WRENCH_S, 42).encode()
    assert len(EncodeStatus(42, *vectors)) == STATUS_SIZE
    status = lcmt_iiwa_status.decode(EncodeStatus(42, *vectors))
    assert list(status.joint_torque_external) == list(vectors[6])


def test_with_utime_restamps_a_command_and_keeps_the_rest():
    command = MakeCommand(5, np.full(7, 0.5), np.arange(7.0))
    again = lcmt_iiwa_command.decode(WithUtime(command.encode(), 99))
    assert again.utime == 99 and list(again.joint_position) == [0.5] * 7
    assert list(again.joint_torque) == list(range(7))


def test_a_hold_request_has_no_joints_and_a_command_is_none():
    hold = lcmt_iiwa_command.decode(MakeHoldRequest(7).encode())
    assert IsHoldRequest(hold) and hold.utime == 7
    assert not IsHoldRequest(MakeCommand(7, np.zeros(7), np.zeros(7)))


def test_status_problem_names_what_is_wrong_with_the_bytes():
    vectors = [np.zeros(7)] * 7
    good = EncodeStatus(11, *vectors)
    assert StatusProblem(good) == (11, None)
    assert "too short" in StatusProblem(good[:10])[1]
    assert StatusProblem(good[:10])[0] is None
    assert "fingerprint" in StatusProblem(MakeHoldRequest(3).encode())[1]
    assert StatusProblem(SixJointStatus(12)) == (12, "a status of 6 joints, expected 7")
    assert "bytes, expected" in StatusProblem(good + b"x")[1]


def test_a_wrench_is_well_formed_only_with_its_size_and_fingerprint():
    data = EncodeWrench(WRENCH_S, 1)
    assert WrenchIsWellFormed(data)
    assert not WrenchIsWellFormed(data[:-1])
    assert not WrenchIsWellFormed(b"\0" * 8 + data[8:])


def test_an_rgba_image_round_trips_and_grey_png_decodes_to_rgba():
    rgba = np.random.default_rng(1).integers(0, 256, (4, 5, 4), dtype=np.uint8)
    msg = lcmt_image.decode(EncodeRgbaImage(rgba, 8).encode())
    np.testing.assert_array_equal(DecodeImageToRgba(msg), rgba)
    grey = np.arange(20, dtype=np.uint8).reshape(4, 5) * 10
    png = lcmt_image()
    png.height, png.width, png.row_stride = 4, 5, 5
    png.data = cv2.imencode(".png", grey)[1].tobytes()
    png.size = len(png.data)
    png.pixel_format, png.channel_type, png.compression_method = PIXEL_FORMAT_GRAY, 1, \
        COMPRESSION_PNG
    out = DecodeImageToRgba(png)
    np.testing.assert_array_equal(out[..., 0], grey)
    np.testing.assert_array_equal(out[..., 2], grey)
    assert np.all(out[..., 3] == 255)


def test_an_image_that_cannot_be_decoded_is_refused():
    with pytest.raises(ValueError, match=r"expected an \(h, w, 4\) array"):
        EncodeRgbaImage(np.zeros((4, 5, 3), np.uint8), 0)
    msg = EncodeRgbaImage(np.zeros((4, 5, 4), np.uint8), 0)
    msg.data = msg.data[:-1]
    msg.size = len(msg.data)
    with pytest.raises(ValueError, match="cannot hold 4 rows"):
        DecodeImageToRgba(msg)
    msg = EncodeRgbaImage(np.zeros((4, 5, 4), np.uint8), 0)
    msg.compression_method = 9
    with pytest.raises(ValueError, match="compression_method 9"):
        DecodeImageToRgba(msg)


def test_the_measurements_are_the_named_fields_of_the_message():
    rng = np.random.default_rng(4)
    q, v, q_cmd, q_ipo, tau, tau_cmd, tau_ext = (rng.normal(size=7) for _ in range(7))
    data = MakeStatus(8000, q, v, q_cmd, q_ipo, tau, tau_cmd, tau_ext).encode()
    msg = lcmt_iiwa_status.decode(data)
    got = StatusMeasurements(data)
    assert got.shape == (sum(size for _, size in STATUS_MEASUREMENTS),)
    expected = np.concatenate([getattr(msg, name) for name, _ in STATUS_MEASUREMENTS])
    np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(got[:7], q)
    np.testing.assert_array_equal(got[21:], tau_ext)


def test_a_status_not_of_seven_joints_reads_nan():
    data = SixJointStatus(5)
    assert StatusProblem(data)[1] == "a status of 6 joints, expected 7"
    assert np.all(np.isnan(StatusMeasurements(data)))
    assert np.all(np.isnan(StatusMeasurements(b"not a status")))
