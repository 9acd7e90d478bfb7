"""The FRI 1.x packet layouts, byte by byte, against an independent struct format.

The struct formats below are written from friComm.h's field list (order and
C types, little-endian, no implicit padding) independently of the numpy
dtypes in grinding.hardware.fri_packets; the sizes are the header's own constants.
"""

import struct

import numpy as np
import pytest

from grinding.hardware import fri_packets as fri

# friComm.h's size constants.
SIZES = {
    "HEADER_DTYPE": 8, "KRL_DTYPE": 132, "STATISTICS_DTYPE": 20, "INTF_DTYPE": 40,
    "ROBOT_STATE_DTYPE": 36, "ROBOT_DATA_DTYPE": 175 * 4, "ROBOT_COMMAND_DTYPE": 59 * 4,
    "MSR_DTYPE": 8 + 132 + 40 + 36 + 700, "CMD_DTYPE": 8 + 132 + 236,
}

HEADER = "4H"
KRL = "16f16i2H"
INTF = "f2H3f" + "4fI"
ROBOT_STATE = "4H7f"
ROBOT_DATA = "7f12f7f7f12f12f7f7f6f42f49f7f"
ROBOT_COMMAND = "I7f12f7f6f7f7f6f6f"
MSR_FORMAT = "<" + HEADER + KRL + INTF + ROBOT_STATE + ROBOT_DATA
CMD_FORMAT = "<" + HEADER + KRL + ROBOT_COMMAND


@pytest.mark.parametrize("name,size", SIZES.items())
def test_block_sizes_are_the_headers(name, size):
    assert getattr(fri, name).itemsize == size


def test_struct_formats_have_the_same_sizes():
    assert struct.calcsize(MSR_FORMAT) == fri.MSR_SIZE == 916
    assert struct.calcsize(CMD_FORMAT) == fri.CMD_SIZE == 376


def test_byte_order_check_of_the_header():
    # FRI_CHECK_BYTE_ORDER: the float pi is 0x40490FDB, least significant byte first.
    assert np.array([np.pi], "<f4").tobytes() == bytes([0xDB, 0x0F, 0x49, 0x40])


def _expand(fmt: str) -> list[str]:
    codes, count = [], ""
    for ch in fmt.lstrip("<"):
        if ch.isdigit():
            count += ch
        else:
            codes += [ch] * int(count or 1)
            count = ""
    return codes


def _random_fields(fmt: str, rng) -> list:
    values = []
    for code in _expand(fmt):
        if code == "f":
            values.append(float(np.float32(rng.uniform(-10, 10))))
        elif code == "H":
            values.append(int(rng.integers(0, 2**16)))
        elif code == "I":
            values.append(int(rng.integers(0, 2**32)))
        else:
            values.append(int(rng.integers(-(2**31), 2**31)))
    return values


def _leaves(dtype: np.dtype, prefix=()):
    """The dtype's leaf fields in memory order, with their element counts."""
    for name in dtype.names:
        sub, _ = dtype.fields[name][:2]
        if sub.names:
            yield from _leaves(sub, prefix + (name,))
        else:
            yield prefix + (name,), int(np.prod(sub.shape)) if sub.shape else 1


def _fill(packet: np.ndarray, values: list) -> None:
    i = 0
    for path, n in _leaves(packet.dtype):
        node = packet
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = values[i] if n == 1 else values[i:i + n]
        i += n
    assert i == len(values)


@pytest.mark.parametrize("new,fmt", [(fri.NewMeasurement, MSR_FORMAT),
                                     (fri.NewCommand, CMD_FORMAT)])
def test_every_field_lands_where_the_struct_puts_it(new, fmt, rng):
    values = _random_fields(fmt, rng)
    packet = new()
    _fill(packet, values)
    assert fri.Encode(packet) == struct.pack(fmt, *values)


def test_named_offsets():
    # A few offsets a reader of friComm.h can check by hand.
    msr = fri.MSR_DTYPE
    data = msr.fields["data"][1]
    assert msr.fields["intf"][1] == 140 and msr.fields["robot"][1] == 180 and data == 216
    assert data + fri.ROBOT_DATA_DTYPE.fields["tau_msr"][1] == 216 + 4 * (7 + 12 + 7 + 7 + 24)
    cmd = fri.CMD_DTYPE.fields["cmd"][1]
    rc = fri.ROBOT_COMMAND_DTYPE.fields
    assert cmd == 140
    assert [rc[n][1] for n in ("flags", "q", "X", "tau_add", "F_tcp_add", "stiffness",
                               "damping")] == [0, 4, 32, 80, 108, 132, 160]


def test_round_trip_and_header():
    p = fri.NewMeasurement()
    p["head"]["send_seq"] = 65535
    p["data"]["q_msr"] = np.arange(7) * 0.1
    q = fri.DecodeMeasurement(fri.Encode(p))
    assert int(q["head"]["send_seq"]) == 65535
    assert int(q["head"]["datagram_id"]) == 0x2006 and int(q["head"]["packet_size"]) == 916
    np.testing.assert_array_equal(q["data"]["q_msr"], np.float32(np.arange(7) * 0.1))
    c = fri.DecodeCommand(fri.Encode(fri.NewCommand()))
    assert int(c["head"]["datagram_id"]) == 0x1005 and int(c["head"]["packet_size"]) == 376
    assert fri.CMD_JOINT_IMPEDANCE == 0x35


@pytest.mark.parametrize("data,match", [
    (b"\x00" * 100, "100 bytes, expected 916"),
    (fri.Encode(fri.NewCommand()), "376 bytes, expected 916"),
])
def test_malformed_measurements_are_refused(data, match):
    with pytest.raises(fri.FriPacketError, match=match):
        fri.DecodeMeasurement(data)


def test_wrong_datagram_id_or_size_field_is_refused():
    p = fri.NewMeasurement()
    p["head"]["datagram_id"] = fri.DATAGRAM_ID_CMD
    with pytest.raises(fri.FriPacketError, match="datagram id 0x1005, expected 0x2006"):
        fri.DecodeMeasurement(fri.Encode(p))
    p = fri.NewMeasurement()
    p["head"]["packet_size"] = 900
    with pytest.raises(fri.FriPacketError, match="header says 900"):
        fri.DecodeMeasurement(fri.Encode(p))


@pytest.mark.parametrize("new,old,delta", [(1, 0, 1), (0, 65535, 1), (5, 5, 0), (3, 10, -7),
                                           (10, 65530, 16), (40000, 0, -25536)])
def test_sequence_delta_wraps(new, old, delta):
    assert fri.SequenceDelta(new, old) == delta
