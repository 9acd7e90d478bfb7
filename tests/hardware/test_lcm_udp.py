"""LCM between processes over unicast UDP on 127.0.0.1 (grinding.hardware.lcm_udp)."""

import pytest

from grinding.hardware.lcm_udp import DecodeShortMessage, EncodeShortMessage, UdpLcm


def _pair():
    a, b = UdpLcm(), UdpLcm()
    a.AddPeer(b.address)
    b.AddPeer(a.address)
    return a, b


def _await(bus, n, timeout_s=2.0):
    handled = 0
    while handled < n and bus.WaitForMessage(timeout_s):
        handled += bus.HandleSubscriptions(0)
    return handled


def test_messages_reach_the_peer_and_the_publisher_itself():
    a, b = _pair()
    got_a, got_b, every = [], [], []
    a.Subscribe("X", got_a.append)
    b.Subscribe("X", got_b.append)
    b.SubscribeAllChannels(lambda channel, data: every.append((channel, data)))
    a.Publish("X", b"one")
    a.Publish("Y", b"two")
    assert _await(b, 2) == 2
    assert got_b == [b"one"] and every == [("X", b"one"), ("Y", b"two")]
    assert a.HandleSubscriptions(0) == 2 and got_a == [b"one"]  # its own, as LCM's multicast
    a.Close()
    b.Close()


def test_a_publishers_own_message_is_handled_right_after_the_handler_that_sent_it():
    a, b = _pair()
    order = []

    def answer(data):
        order.append(("status", data))
        b.Publish("COMMAND", b"answer to " + data)

    b.Subscribe("STATUS", answer)
    b.Subscribe("COMMAND", lambda d: order.append(("command", d)))
    for k in range(3):
        a.Publish("STATUS", bytes([48 + k]))
    _await(b, 6)
    assert order == [("status", b"0"), ("command", b"answer to 0"), ("status", b"1"),
                     ("command", b"answer to 1"), ("status", b"2"), ("command", b"answer to 2")]
    a.Close()
    b.Close()


def test_the_datagrams_are_lcms_own_and_strangers_are_dropped():
    a = UdpLcm()
    datagram = EncodeShortMessage(7, "LWR_STATUS", b"payload")
    assert datagram[:4] == b"LC02" and DecodeShortMessage(datagram) == ("LWR_STATUS", b"payload")
    assert DecodeShortMessage(b"LC03" + datagram[4:]) is None
    assert DecodeShortMessage(b"LC02\0\0\0\0nonul") is None
    stranger = UdpLcm()  # not a peer of a
    got = []
    a.SubscribeAllChannels(lambda c, d: got.append(c))
    stranger.AddPeer(a.address)
    stranger.Publish("X", b"x")
    a.WaitForMessage(1.0)
    a.HandleSubscriptions(0)
    assert got == [] and a.dropped == 1
    a.Close()
    stranger.Close()


def test_only_loopback_addresses():
    with pytest.raises(ValueError, match="not a loopback address"):
        UdpLcm("192.168.0.5")
    bus = UdpLcm()
    with pytest.raises(ValueError, match="not a loopback address"):
        bus.AddPeer(("10.0.0.1", 7667))
    with pytest.raises(ValueError, match="does not fit in one datagram"):
        bus.Publish("X", bytes(70000))
    bus.Close()
