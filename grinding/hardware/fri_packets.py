"""The KUKA FRI 1.x UDP packets of the LWR 4+ (KRC2lr), field by field.

Our own layout (numpy structured dtypes) of the structures that KUKA's
``friComm.h`` (FRI 1.0, datagram ids MSR 0x2006 / CMD 0x1005; Schreiber,
Stemmer et al., as redistributed with CentroEPiaggio/kuka-lwr in
``lwr_hw/include/fri/``) defines; field names are ours, the order, types and
sizes are the header's. Facts used:

- every value little-endian; floats IEEE 754 single precision; 4-byte
  packing with the padding written out (the KRL block's ``fill``), so the
  packed dtypes below have the C layout exactly;
- the KRC sends one measurement packet (:data:`MSR_DTYPE`, 916 bytes) per
  FRI cycle; the remote answers each with one command packet
  (:data:`CMD_DTYPE`, 376 bytes) whose header reflects the measurement's
  sequence counter (16-bit counters that wrap to 0);
- joint-impedance commands set the flags JNTPOS | JNTTRQ | JNTSTIFF |
  JNTDAMP; while the interface is not in command mode (or the drives are
  off) the remote mirrors the KRC's commanded position
  (``q_cmd + q_cmd_fri_offset``) to stay in sync.

Blocks (sizes in bytes): header 8, KRL data 132, interface state 40 (with
statistics 20), robot state 36, robot data 700, robot command 236.

Two ways to the bytes. The numpy records (:func:`NewMeasurement`,
:func:`DecodeMeasurement`, ...) hold every field, for the simulated KRC and the
tests. The bridge's cycle reads and writes only the fields it uses, with
``struct`` formats generated from the same dtypes (:func:`ReadMeasurement`,
:class:`CommandWriter`): a few microseconds a packet, as Python numbers.
"""

from __future__ import annotations

import enum
import struct
from typing import NamedTuple

import numpy as np

NUM_JOINTS = 7  # managed joints of the LWR
KRL_SIZE = 16  # user reals / ints exchanged with the KRL program
FRAME_SIZE = 12  # a 3x4 homogeneous frame, row major
CART_SIZE = 6  # a Cartesian vector

DATAGRAM_ID_MSR = 0x2006
DATAGRAM_ID_CMD = 0x1005



class FriState(enum.IntEnum):
    """The interface's state (FRI_STATE)."""

    OFF = 0  # no active interface
    MON = 1  # monitor mode: the KRC executes its own (KRL's) setpoints
    CMD = 2  # command mode: the KRC executes the remote's commands


class Quality(enum.IntEnum):
    """The KRC's rating of the link (FRI_QUALITY): commanding is allowed from BAD up."""

    UNACCEPTABLE = 0
    BAD = 1
    OK = 2
    PERFECT = 3


STATE_OFF, STATE_MON, STATE_CMD = FriState.OFF, FriState.MON, FriState.CMD
QUALITY_UNACCEPTABLE, QUALITY_BAD, QUALITY_OK, QUALITY_PERFECT = (
    Quality.UNACCEPTABLE, Quality.BAD, Quality.OK, Quality.PERFECT)
QUALITY_NAMES = {int(q): q.name for q in Quality}
STATE_NAMES = {int(s): s.name for s in FriState}
# Active controller of the KRC.
CTRL_OTHER, CTRL_POSITION, CTRL_CART_IMP, CTRL_JNT_IMP = 0, 1, 2, 3
# Command flags: which fields of the command block the KRC reads.
CMD_JNTPOS = 0x0001
CMD_JNTTRQ = 0x0004
CMD_JNTSTIFF = 0x0010
CMD_JNTDAMP = 0x0020
CMD_CARTPOS = 0x0100
CMD_TCPFT = 0x0400
CMD_CARTSTIFF = 0x1000
CMD_CARTDAMP = 0x2000
CMD_JOINT_IMPEDANCE = CMD_JNTPOS | CMD_JNTTRQ | CMD_JNTSTIFF | CMD_JNTDAMP
# Power field with all seven drives on (one bit a drive).
ALL_DRIVES_ON = (1 << NUM_JOINTS) - 1

_F = "<f4"
_U16 = "<u2"
_U32 = "<u4"
_I32 = "<i4"

HEADER_DTYPE = np.dtype([
    ("send_seq", _U16),  # the sender's counter, +1 a packet
    ("refl_seq", _U16),  # the counter of the last packet received
    ("packet_size", _U16),  # bytes of the whole packet
    ("datagram_id", _U16),  # DATAGRAM_ID_MSR or DATAGRAM_ID_CMD
])

KRL_DTYPE = np.dtype([
    ("real", _F, (KRL_SIZE,)),  # $FRI_TO_REA[] / $FRI_FRM_REA[]
    ("int", _I32, (KRL_SIZE,)),  # $FRI_TO_INT[] / $FRI_FRM_INT[]
    ("bool", _U16),  # 16 booleans, one bit each
    ("fill", _U16),  # padding to 4 bytes
])

STATISTICS_DTYPE = np.dtype([
    ("answer_rate", _F),  # averages over the last 100 packets
    ("latency_s", _F),
    ("jitter_s", _F),
    ("miss_rate", _F),
    ("miss_counter", _U32),  # answers missed in total
])

INTF_DTYPE = np.dtype([
    ("timestamp_s", _F),  # the KRC's clock
    ("state", _U16),  # STATE_*
    ("quality", _U16),  # QUALITY_*
    ("msr_sample_time_s", _F),  # configured cycle of measurement packets
    ("cmd_sample_time_s", _F),  # configured cycle of command packets
    ("safety_limits", _F),
    ("stat", STATISTICS_DTYPE),
])

ROBOT_STATE_DTYPE = np.dtype([
    ("power", _U16),  # drives powered, one bit each
    ("control", _U16),  # CTRL_*
    ("error", _U16),  # drive errors (power off)
    ("warning", _U16),
    ("temperature", _F, (NUM_JOINTS,)),
])

ROBOT_DATA_DTYPE = np.dtype([
    ("q_msr", _F, (NUM_JOINTS,)),  # measured joint angles [rad]
    ("X_msr", _F, (FRAME_SIZE,)),  # measured Cartesian frame [m]
    ("q_cmd", _F, (NUM_JOINTS,)),  # KRL's commanded angles, before FRI [rad]
    ("q_cmd_fri_offset", _F, (NUM_JOINTS,)),  # FRI's offset to them [rad]
    ("X_cmd", _F, (FRAME_SIZE,)),
    ("X_cmd_fri_offset", _F, (FRAME_SIZE,)),
    ("tau_msr", _F, (NUM_JOINTS,)),  # measured joint torques [N.m]
    ("tau_ext", _F, (NUM_JOINTS,)),  # estimated external torques [N.m]
    ("F_tcp_ext", _F, (CART_SIZE,)),  # estimated TCP wrench: Fx Fy Fz Tz Ty Tx
    ("jacobian", _F, (CART_SIZE * NUM_JOINTS,)),  # row major, 6 x 7
    ("mass_matrix", _F, (NUM_JOINTS * NUM_JOINTS,)),
    ("gravity", _F, (NUM_JOINTS,)),  # gravity torques [N.m]
])

ROBOT_COMMAND_DTYPE = np.dtype([
    ("flags", _U32),  # CMD_* bits
    ("q", _F, (NUM_JOINTS,)),  # joint setpoints [rad]
    ("X", _F, (FRAME_SIZE,)),  # Cartesian setpoint [m]
    ("tau_add", _F, (NUM_JOINTS,)),  # additive joint torques [N.m]
    ("F_tcp_add", _F, (CART_SIZE,)),  # additive TCP wrench
    ("stiffness", _F, (NUM_JOINTS,)),  # joint stiffness [N.m/rad]
    ("damping", _F, (NUM_JOINTS,)),  # normalised joint damping [-]
    ("cart_stiffness", _F, (CART_SIZE,)),
    ("cart_damping", _F, (CART_SIZE,)),
])

MSR_DTYPE = np.dtype([
    ("head", HEADER_DTYPE),
    ("krl", KRL_DTYPE),
    ("intf", INTF_DTYPE),
    ("robot", ROBOT_STATE_DTYPE),
    ("data", ROBOT_DATA_DTYPE),
])

CMD_DTYPE = np.dtype([
    ("head", HEADER_DTYPE),
    ("krl", KRL_DTYPE),
    ("cmd", ROBOT_COMMAND_DTYPE),
])

MSR_SIZE = MSR_DTYPE.itemsize
CMD_SIZE = CMD_DTYPE.itemsize

# The KRL reals that carry the F/T wrench when the KRC forwards it
# (hardware.ft_source "krl"): fx fy fz [N], tx ty tz [N.m], in S.
KRL_FT_SLICE = slice(0, 6)


class FriPacketError(ValueError):
    """A datagram is not the FRI packet it should be; the message says why."""


def NewMeasurement() -> np.ndarray:
    """A zeroed measurement packet (0-d record array) with its header filled."""
    p = np.zeros((), MSR_DTYPE)
    p["head"]["packet_size"] = MSR_SIZE
    p["head"]["datagram_id"] = DATAGRAM_ID_MSR
    return p


def NewCommand() -> np.ndarray:
    """A zeroed command packet (0-d record array) with its header filled."""
    p = np.zeros((), CMD_DTYPE)
    p["head"]["packet_size"] = CMD_SIZE
    p["head"]["datagram_id"] = DATAGRAM_ID_CMD
    return p


def _Decode(data: bytes, dtype: np.dtype, datagram_id: int, what: str) -> np.ndarray:
    if len(data) != dtype.itemsize:
        raise FriPacketError(f"{what} packet of {len(data)} bytes, expected {dtype.itemsize}")
    p = np.frombuffer(data, dtype=dtype, count=1).reshape(()).copy()
    got_id = int(p["head"]["datagram_id"])
    if got_id != datagram_id:
        raise FriPacketError(
            f"{what} packet with datagram id 0x{got_id:04x}, expected 0x{datagram_id:04x}")
    size = int(p["head"]["packet_size"])
    if size != dtype.itemsize:
        raise FriPacketError(f"{what} packet whose header says {size} bytes, not "
                             f"{dtype.itemsize}")
    return p


def DecodeMeasurement(data: bytes) -> np.ndarray:
    """Parses a measurement packet (KRC -> remote).

    Raises:
        FriPacketError: If its size, header size or datagram id is wrong.
    """
    return _Decode(data, MSR_DTYPE, DATAGRAM_ID_MSR, "measurement")


def DecodeCommand(data: bytes) -> np.ndarray:
    """Parses a command packet (remote -> KRC).

    Raises:
        FriPacketError: If its size, header size or datagram id is wrong.
    """
    return _Decode(data, CMD_DTYPE, DATAGRAM_ID_CMD, "command")


def Encode(packet: np.ndarray) -> bytes:
    """The bytes of a measurement or command packet."""
    return packet.tobytes()


def SequenceDelta(new: int, old: int) -> int:
    """How many packets ``new`` is after ``old`` on a 16-bit wrapping counter.

    Returns a value in [-32768, 32767]: 1 for the next packet, <= 0 for a
    repeated or older one.
    """
    return ((int(new) - int(old) + 0x8000) & 0xFFFF) - 0x8000


# ---------------------------------------------------------------------------
# The bridge's cycle: the fields it reads and writes, by struct formats
# generated from the dtypes above (one layout, two readers).

_STRUCT_CODES = {"<f4": "f", "<u2": "H", "<u4": "I", "<i4": "i"}


def _Field(dtype: np.dtype, path: str) -> tuple[int, str, int]:
    """(byte offset, struct code, count) of a dotted field of a packed dtype."""
    offset = 0
    for name in path.split("."):
        dtype, at = dtype.fields[name][:2]
        offset += at
    count = 1
    if dtype.subdtype is not None:
        dtype, shape = dtype.subdtype
        count = int(np.prod(shape))
    return offset, _STRUCT_CODES[dtype.str], count


def _Format(dtype: np.dtype, fields: tuple[tuple[str, int], ...]) -> tuple[struct.Struct, list]:
    """One little-endian struct over ``fields`` ((dotted path, elements read), in
    offset order), the bytes between them skipped; and each field's slice of
    the unpacked tuple."""
    fmt, at, slices, start = "<", 0, [], 0
    for path, count in fields:
        offset, code, size = _Field(dtype, path)
        if offset < at or count > size:
            raise ValueError(f"fri_packets: field {path} out of order or too short")
        fmt += "x" * (offset - at) + code * count
        at = offset + count * struct.calcsize("<" + code)
        slices.append(slice(start, start + count))
        start += count
    return struct.Struct(fmt), slices


class Measurement(NamedTuple):
    """The fields of a measurement packet the bridge reads, as Python numbers.

    The joint vectors are tuples of 7 floats; ``krl_ft`` the KRL reals 1-6
    (fx fy fz tx ty tz when the KRC forwards the F/T wrench); ``statistics``
    the KRC's own (answer rate, latency [s], jitter [s], miss rate, miss counter).
    """

    send_seq: int
    krl_ft: tuple[float, ...]
    timestamp_s: float
    state: int
    quality: int
    statistics: tuple[float, ...]
    power: int
    control: int
    error: int
    q_msr: tuple[float, ...]
    q_cmd: tuple[float, ...]
    q_cmd_fri_offset: tuple[float, ...]
    tau_msr: tuple[float, ...]
    tau_ext: tuple[float, ...]


STATISTICS_NAMES = STATISTICS_DTYPE.names
_FT_COUNT = len(range(*KRL_FT_SLICE.indices(KRL_SIZE)))
_MSR_STRUCT, _MSR_SLICES = _Format(MSR_DTYPE, (
    ("head.send_seq", 1), ("head.packet_size", 1), ("head.datagram_id", 1),
    ("krl.real", _FT_COUNT), ("intf.timestamp_s", 1), ("intf.state", 1), ("intf.quality", 1),
    *((f"intf.stat.{name}", 1) for name in STATISTICS_NAMES),
    ("robot.power", 1), ("robot.control", 1), ("robot.error", 1),
    ("data.q_msr", NUM_JOINTS), ("data.q_cmd", NUM_JOINTS),
    ("data.q_cmd_fri_offset", NUM_JOINTS), ("data.tau_msr", NUM_JOINTS),
    ("data.tau_ext", NUM_JOINTS)))
_SEQ, _SIZE, _ID = (s.start for s in _MSR_SLICES[:3])
_FT = _MSR_SLICES[3]
_TIME, _STATE, _QUALITY = (s.start for s in _MSR_SLICES[4:7])
_STAT = slice(_MSR_SLICES[7].start, _MSR_SLICES[6 + len(STATISTICS_NAMES)].stop)
_POWER, _CONTROL, _ERROR = (s.start for s in _MSR_SLICES[-8:-5])
_Q, _QCMD, _QOFF, _TAU, _TAUEXT = _MSR_SLICES[-5:]


def ReadMeasurement(data: bytes) -> Measurement:
    """The bridge's fields of a measurement packet (KRC -> remote).

    Checks what :func:`DecodeMeasurement` checks (size, header size, datagram
    id) and reads the same bytes.

    Raises:
        FriPacketError: If its size, header size or datagram id is wrong.
    """
    if len(data) != MSR_SIZE:
        raise FriPacketError(f"measurement packet of {len(data)} bytes, expected {MSR_SIZE}")
    v = _MSR_STRUCT.unpack_from(data)
    if v[_ID] != DATAGRAM_ID_MSR:
        raise FriPacketError(f"measurement packet with datagram id 0x{v[_ID]:04x}, expected "
                             f"0x{DATAGRAM_ID_MSR:04x}")
    if v[_SIZE] != MSR_SIZE:
        raise FriPacketError(f"measurement packet whose header says {v[_SIZE]} bytes, not "
                             f"{MSR_SIZE}")
    return Measurement(v[_SEQ], v[_FT], v[_TIME], v[_STATE], v[_QUALITY], v[_STAT], v[_POWER],
                       v[_CONTROL], v[_ERROR], v[_Q], v[_QCMD], v[_QOFF], v[_TAU], v[_TAUEXT])


class CommandWriter:
    """Joint-impedance command packets (remote -> KRC), written into one buffer.

    The buffer starts as :func:`NewCommand` with the joint-impedance flags;
    :meth:`Write` fills the header's two counters, KRL int 1 and the KRL
    bools, and the four joint vectors, and returns the packet's bytes.
    """

    _VECTORS = ("q", "tau_add", "stiffness", "damping")

    def __init__(self):
        packet = NewCommand()
        packet["cmd"]["flags"] = CMD_JOINT_IMPEDANCE
        self._buffer = bytearray(Encode(packet))
        self._fields = []
        for path in ("head.send_seq", "head.refl_seq", "krl.int", "krl.bool",
                     *(f"cmd.{name}" for name in self._VECTORS)):
            offset, code, count = _Field(CMD_DTYPE, path)
            count = 1 if path == "krl.int" else count  # KRL int 1 alone
            self._fields.append((offset, struct.Struct("<" + code * count)))

    def Write(self, send_seq: int, refl_seq: int, krl_int: int, krl_bool: int, q, tau_add,
              stiffness, damping) -> bytes:
        """The packet's bytes (the vectors, 7 numbers each, as float32 on the wire)."""
        b = self._buffer
        values = (send_seq & 0xFFFF, refl_seq & 0xFFFF, krl_int, krl_bool & 0xFFFF)
        fields = self._fields
        for (offset, fmt), value in zip(fields[:4], values, strict=True):
            fmt.pack_into(b, offset, value)
        for (offset, fmt), vector in zip(fields[4:], (q, tau_add, stiffness, damping),
                                         strict=True):
            fmt.pack_into(b, offset, *vector)
        return bytes(b)
