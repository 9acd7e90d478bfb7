"""LCM messages between processes over unicast UDP on this machine: ``UdpLcm``.

A real installation puts the controller and the bridge on LCM's own UDP
multicast with TTL 0 (``udpm://239.255.76.67:7667?ttl=0``: it never leaves
the machine). The tests and the free-running loopback
(``grinding.diagrams.free_running``) may not use multicast, so their
processes talk over this: the same datagrams LCM's UDP provider sends for a
message that fits in one (LCM's "short message": the magic ``LC02``, a
32-bit sequence number, the channel's name and a NUL, then the encoded
message, big-endian), sent to each named peer on 127.0.0.0/8.

Like LCM's multicast with its loopback on, a process hears its own messages
too: what it publishes is handled by its own subscribers at its next
:meth:`UdpLcm.HandleSubscriptions`. A datagram from anyone but a peer, or
one that is not a short LCM message, is dropped and counted.

It has the calls the project makes on a ``DrakeLcm`` (``Publish``,
``Subscribe``, ``SubscribeAllChannels``, ``HandleSubscriptions``), so the
bridge core, the controller loop and the LCM log recorder take either. It
is not a ``DrakeLcmInterface``: Drake's LCM systems cannot subscribe to it
(the controller loop hands its diagram the messages itself).
"""

from __future__ import annotations

import ipaddress
import select
import socket
import struct
from collections import deque
from collections.abc import Callable

MAGIC_SHORT = 0x4C433032  # "LC02"
_HEADER = struct.Struct(">II")
MAX_DATAGRAM = 65507  # a UDP datagram's payload on IPv4 [bytes]


def EncodeShortMessage(seqno: int, channel: str, data: bytes) -> bytes:
    """One LCM short-message datagram."""
    return _HEADER.pack(MAGIC_SHORT, seqno & 0xFFFFFFFF) + channel.encode("ascii") + b"\0" + data


def DecodeShortMessage(datagram: bytes) -> tuple[str, bytes] | None:
    """(channel, message) of an LCM short-message datagram, or None if it is not one."""
    if len(datagram) < _HEADER.size + 2:
        return None
    magic, _ = _HEADER.unpack_from(datagram)
    end = datagram.find(b"\0", _HEADER.size)
    if magic != MAGIC_SHORT or end < 0:
        return None
    try:
        channel = datagram[_HEADER.size:end].decode("ascii")
    except UnicodeDecodeError:
        return None
    return channel, datagram[end + 1:]


class UdpLcm:
    """An LCM bus over unicast UDP between processes on 127.0.0.0/8 (module docstring).

    Args:
        host, port: Where to receive (port 0: any free one); a loopback address.
        peers: (host, port) of the processes that hear this one's messages
            and are heard by it (more with :meth:`AddPeer`).

    Attributes:
        address: The bound (host, port).
        dropped: Datagrams dropped (not from a peer, or not a short message).

    Raises:
        ValueError: For an address outside 127.0.0.0/8.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 0,
                 peers: tuple[tuple[str, int], ...] = ()):
        _RequireLoopback(host)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self._sock.bind((host, port))
        self._sock.setblocking(False)
        self.address = self._sock.getsockname()
        self._peers: list[tuple[str, int]] = []
        for peer in peers:
            self.AddPeer(peer)
        self._handlers: dict[str, list[Callable[[bytes], None]]] = {}
        self._all: list[Callable[[str, bytes], None]] = []
        self._own: deque[tuple[str, bytes]] = deque()
        self._seqno = 0
        self.dropped = 0

    def AddPeer(self, address: tuple[str, int]) -> None:
        """Adds a process that hears this one's messages and is heard by it."""
        host, port = str(address[0]), int(address[1])
        _RequireLoopback(host)
        if (host, port) not in self._peers:
            self._peers.append((host, port))

    def Subscribe(self, channel: str, handler: Callable[[bytes], None]) -> None:
        """Calls ``handler(message)`` for each message on ``channel``."""
        self._handlers.setdefault(channel, []).append(handler)

    def SubscribeAllChannels(self, handler: Callable[[str, bytes], None]) -> None:
        """Calls ``handler(channel, message)`` for each message on any channel."""
        self._all.append(handler)

    def Publish(self, channel: str, data: bytes) -> None:
        """Sends a message to every peer (and, at the next handling, to this
        process's own subscribers)."""
        datagram = EncodeShortMessage(self._seqno, channel, bytes(data))
        if len(datagram) > MAX_DATAGRAM:
            raise ValueError(f"UdpLcm: a message of {len(data)} bytes on {channel} does not "
                             "fit in one datagram")
        self._seqno += 1
        for peer in self._peers:
            try:
                self._sock.sendto(datagram, peer)
            except (BlockingIOError, ConnectionRefusedError):
                pass  # the peer's buffer is full, or it is gone: the message is lost
        self._own.append((channel, bytes(data)))

    def HandleSubscriptions(self, timeout_millis: int) -> int:
        """Handles every message that has arrived, after waiting up to
        ``timeout_millis`` for the first; returns how many were handled. This
        process's own messages are handled right after the handler that
        published them."""
        if not self._own and timeout_millis > 0:
            select.select([self._sock], [], [], timeout_millis / 1000.0)
        handled = 0
        peers = self._peers
        while True:
            while self._own:
                self._Dispatch(*self._own.popleft())
                handled += 1
            try:
                datagram, source = self._sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return handled
            except ConnectionRefusedError:  # an ICMP error of an earlier send
                continue
            message = DecodeShortMessage(datagram) if source in peers else None
            if message is None:
                self.dropped += 1
                continue
            self._Dispatch(*message)
            handled += 1

    def WaitForMessage(self, timeout_s: float) -> bool:
        """Waits up to ``timeout_s`` (any fraction of a millisecond) for a message to
        handle; whether one is there (handled by the next ``HandleSubscriptions``)."""
        if self._own:
            return True
        return bool(select.select([self._sock], [], [], max(0.0, timeout_s))[0])

    def _Dispatch(self, channel: str, data: bytes) -> None:
        for handler in self._all:
            handler(channel, data)
        for handler in self._handlers.get(channel, ()):
            handler(data)

    def Close(self) -> None:
        """Closes the socket."""
        self._sock.close()


def _RequireLoopback(host: str) -> None:
    try:
        loopback = ipaddress.IPv4Address(str(host)).is_loopback
    except ValueError:
        loopback = False
    if not loopback:
        raise ValueError(f"UdpLcm: {host} is not a loopback address (127.0.0.0/8); between "
                         "machines use LCM's own UDP multicast")
