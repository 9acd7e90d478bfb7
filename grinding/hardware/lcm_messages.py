"""Conversions between the project's signals and Drake's LCM messages.

One place for the hardware path's conventions (Drake's
``manipulation/README.md``: the iiwa messages carry joint vectors as they
are; any sign or order change for the LWR lives here or in the bridge):

- ``lcmt_force_torque`` carries the F/T sample as fx fy fz [N], tx ty tz
  [N.m]: the tool's wrench on the sensor, in the sensor frame S (the
  simulated sensor's meaning, ``grinding.cell.ft_sensor``); the station's
  ``ft_wrench_S`` orders it [tx ty tz fx fy fz] (Drake's spatial force).
- ``lcmt_iiwa_command.utime`` is the ``utime`` of the status it answers (the
  controller is clocked by the status messages): the bridge obeys only a
  command that names a status it has just published (the answer chain) and
  measures the command's age with it. A command with no joints and no
  torques is a hold request (:func:`MakeHoldRequest`): a controller that
  must stop asks the bridge to hold at once.
- The bridge's cycle encodes its status and wrench messages with
  :func:`EncodeStatus` and :func:`EncodeWrench`: the bytes of
  ``MakeStatus(...).encode()`` and ``WrenchToLcm(...).encode()``, from one
  precompiled struct each.
- ``lcmt_image``: uncompressed 8-bit RGB, RGBA or grey, or PNG/JPEG
  compressed (decoded with OpenCV).
"""

from __future__ import annotations

import struct

import numpy as np
from drake import lcmt_force_torque, lcmt_iiwa_command, lcmt_iiwa_status, lcmt_image


def WrenchToLcm(wrench_S: np.ndarray, utime: int) -> lcmt_force_torque:
    """An F/T message from [tx ty tz fx fy fz] in S [N.m, N]."""
    w = np.asarray(wrench_S, float)
    msg = lcmt_force_torque()
    msg.timestamp = int(utime)
    msg.tx, msg.ty, msg.tz, msg.fx, msg.fy, msg.fz = (float(x) for x in w)
    return msg


def WrenchFromLcm(msg: lcmt_force_torque) -> np.ndarray:
    """[tx ty tz fx fy fz] in S [N.m, N] from an F/T message."""
    return np.array([msg.tx, msg.ty, msg.tz, msg.fx, msg.fy, msg.fz], float)


def MakeStatus(utime: int, q: np.ndarray, v: np.ndarray, q_commanded: np.ndarray,
               q_ipo: np.ndarray, tau_measured: np.ndarray, tau_commanded: np.ndarray,
               tau_external: np.ndarray) -> lcmt_iiwa_status:
    """An ``lcmt_iiwa_status`` for 7 joints (SI units, vectors of 7)."""
    msg = lcmt_iiwa_status()
    msg.utime = int(utime)
    msg.num_joints = 7
    msg.joint_position_measured = [float(x) for x in q]
    msg.joint_velocity_estimated = [float(x) for x in v]
    msg.joint_position_commanded = [float(x) for x in q_commanded]
    msg.joint_position_ipo = [float(x) for x in q_ipo]
    msg.joint_torque_measured = [float(x) for x in tau_measured]
    msg.joint_torque_commanded = [float(x) for x in tau_commanded]
    msg.joint_torque_external = [float(x) for x in tau_external]
    return msg


def MakeCommand(utime: int, q: np.ndarray, tau: np.ndarray) -> lcmt_iiwa_command:
    """An ``lcmt_iiwa_command`` with position setpoints and additive torques."""
    msg = lcmt_iiwa_command()
    msg.utime = int(utime)
    msg.num_joints = len(q)
    msg.joint_position = [float(x) for x in q]
    msg.num_torques = len(tau)
    msg.joint_torque = [float(x) for x in tau]
    return msg


def MakeHoldRequest(utime: int) -> lcmt_iiwa_command:
    """A hold request: a command with no joints and no torques (``utime``: the last
    status heard). The bridge latches its safe hold on it, whatever its state."""
    msg = lcmt_iiwa_command()
    msg.utime = int(utime)
    msg.num_joints = msg.num_torques = 0
    msg.joint_position = []
    msg.joint_torque = []
    return msg


def IsHoldRequest(msg: lcmt_iiwa_command) -> bool:
    """Whether a command is a hold request (:func:`MakeHoldRequest`)."""
    return msg.num_joints == 0 and msg.num_torques == 0


# LCM's encoding: the type's 8-byte fingerprint, then the fields big-endian in
# the order of the .lcm file (utime int64, num_joints int32, then the seven
# double arrays of lcmt_iiwa_status; timestamp int64 and six doubles of
# lcmt_force_torque).
_STATUS = struct.Struct(">8sqi49d")
_STATUS_FINGERPRINT = lcmt_iiwa_status._get_packed_fingerprint()
_WRENCH = struct.Struct(">8sq6d")
_WRENCH_FINGERPRINT = lcmt_force_torque._get_packed_fingerprint()


STATUS_SIZE = _STATUS.size  # an encoded lcmt_iiwa_status of 7 joints [bytes]
_STATUS_HEAD = struct.Struct(">8sqi")
_WRENCH_SIZE = _WRENCH.size


def WithUtime(encoded: bytes, utime: int) -> bytes:
    """An encoded ``lcmt_iiwa_command`` or ``lcmt_iiwa_status`` with its ``utime``
    replaced (the first field, after the 8-byte fingerprint)."""
    return encoded[:8] + struct.pack(">q", int(utime)) + encoded[16:]


def StatusProblem(data: bytes) -> tuple[int | None, str | None]:
    """(utime, None) for an encoded ``lcmt_iiwa_status`` of 7 joints, else (utime or
    None, why not): the controller lets no other status reach its diagram."""
    if len(data) < _STATUS_HEAD.size:
        return None, f"{len(data)} bytes, too short for an lcmt_iiwa_status"
    fingerprint, utime, joints = _STATUS_HEAD.unpack_from(data)
    if fingerprint != _STATUS_FINGERPRINT:
        return None, "not an lcmt_iiwa_status (its fingerprint differs)"
    if joints != 7:
        return utime, f"a status of {joints} joints, expected 7"
    if len(data) != STATUS_SIZE:
        return utime, f"a status of {len(data)} bytes, expected {STATUS_SIZE} for 7 joints"
    return utime, None


# What the controller reads of a status, in StatusMeasurements' order: (port, size).
STATUS_MEASUREMENTS = (("joint_position_measured", 7), ("joint_velocity_estimated", 7),
                       ("joint_torque_measured", 7), ("joint_torque_external", 7))
_MEASURED_SLICES = (slice(3, 10), slice(10, 17), slice(31, 38), slice(45, 52))


def StatusMeasurements(data: bytes) -> np.ndarray:
    """[q, v, tau_measured, tau_external] (28) of an encoded ``lcmt_iiwa_status`` of 7
    joints (``STATUS_MEASUREMENTS``); all NaN for any other message (the safety
    supervisor then holds: ``non_finite``)."""
    if StatusProblem(data)[1] is not None:
        return np.full(28, np.nan)
    fields = _STATUS.unpack(data)
    return np.array([x for part in _MEASURED_SLICES for x in fields[part]], float)


def WrenchIsWellFormed(data: bytes) -> bool:
    """Whether ``data`` is an encoded ``lcmt_force_torque``."""
    return len(data) == _WRENCH_SIZE and data[:8] == _WRENCH_FINGERPRINT


def EncodeStatus(utime: int, q, v, q_commanded, q_ipo, tau_measured, tau_commanded,
                 tau_external) -> bytes:
    """The bytes of ``MakeStatus(...).encode()`` (7 joints; sequences of 7 numbers)."""
    return _STATUS.pack(_STATUS_FINGERPRINT, utime, 7, *q, *v, *q_commanded, *q_ipo,
                        *tau_measured, *tau_commanded, *tau_external)


def EncodeWrench(wrench_S, utime: int) -> bytes:
    """The bytes of ``WrenchToLcm(wrench_S, utime).encode()`` ([tx ty tz fx fy fz] in S)."""
    tx, ty, tz, fx, fy, fz = wrench_S
    return _WRENCH.pack(_WRENCH_FINGERPRINT, utime, fx, fy, fz, tx, ty, tz)


# lcmt_image constants (drake/lcmtypes/lcmt_image.lcm).
PIXEL_FORMAT_GRAY = 0
PIXEL_FORMAT_RGB = 1
PIXEL_FORMAT_RGBA = 4
CHANNEL_TYPE_UINT8 = 1
COMPRESSION_NONE = 0
COMPRESSION_JPEG = 2
COMPRESSION_PNG = 3


def EncodeRgbaImage(rgba: np.ndarray, utime: int) -> lcmt_image:
    """An uncompressed RGBA ``lcmt_image`` from an (h, w, 4) uint8 array."""
    rgba = np.ascontiguousarray(rgba, dtype=np.uint8)
    if rgba.ndim != 3 or rgba.shape[2] != 4:
        raise ValueError(f"EncodeRgbaImage: expected an (h, w, 4) array, got {rgba.shape}")
    msg = lcmt_image()
    msg.header.utime = int(utime)
    msg.height, msg.width = rgba.shape[:2]
    msg.row_stride = msg.width * 4
    msg.data = rgba.tobytes()
    msg.size = len(msg.data)
    msg.bigendian = False
    msg.pixel_format = PIXEL_FORMAT_RGBA
    msg.channel_type = CHANNEL_TYPE_UINT8
    msg.compression_method = COMPRESSION_NONE
    return msg


def DecodeImageToRgba(msg: lcmt_image) -> np.ndarray:
    """An (h, w, 4) uint8 RGBA array from an ``lcmt_image``.

    Raises:
        ValueError: For a pixel format, channel type or compression this
            cannot decode, or a size that does not match the header.
    """
    if msg.channel_type != CHANNEL_TYPE_UINT8:
        raise ValueError(f"lcmt_image: channel_type {msg.channel_type} is not uint8")
    channels = {PIXEL_FORMAT_GRAY: 1, PIXEL_FORMAT_RGB: 3, PIXEL_FORMAT_RGBA: 4}
    if msg.pixel_format not in channels:
        raise ValueError(f"lcmt_image: pixel_format {msg.pixel_format} is not grey, RGB or RGBA")
    n = channels[msg.pixel_format]
    data = bytes(msg.data)
    if msg.compression_method in (COMPRESSION_JPEG, COMPRESSION_PNG):
        import cv2

        flag = cv2.IMREAD_GRAYSCALE if n == 1 else cv2.IMREAD_UNCHANGED
        img = cv2.imdecode(np.frombuffer(data, np.uint8), flag)
        if img is None:
            raise ValueError("lcmt_image: the compressed data does not decode")
        if img.ndim == 2:
            img = img[:, :, None]
        elif img.shape[2] == 3:
            img = img[:, :, ::-1]  # OpenCV decodes BGR
        elif img.shape[2] == 4:
            img = img[:, :, [2, 1, 0, 3]]
        n = img.shape[2]
    elif msg.compression_method == COMPRESSION_NONE:
        if msg.row_stride < msg.width * n or len(data) < msg.row_stride * msg.height:
            raise ValueError(
                f"lcmt_image: {len(data)} bytes cannot hold {msg.height} rows of stride "
                f"{msg.row_stride} ({msg.width} x {n} bytes)")
        rows = np.frombuffer(data, np.uint8)[: msg.row_stride * msg.height]
        img = rows.reshape(msg.height, msg.row_stride)[:, : msg.width * n]
        img = img.reshape(msg.height, msg.width, n)
    else:
        raise ValueError(f"lcmt_image: compression_method {msg.compression_method} unsupported")
    if img.shape[:2] != (msg.height, msg.width):
        raise ValueError(f"lcmt_image: decoded {img.shape[:2]}, header says "
                         f"{(msg.height, msg.width)}")
    out = np.empty((msg.height, msg.width, 4), np.uint8)
    if n == 1:
        out[:, :, :3] = img
        out[:, :, 3] = 255
    elif n == 3:
        out[:, :, :3] = img
        out[:, :, 3] = 255
    else:
        out[:] = img
    return out
