"""What the bridge takes from the ground station per tick: bounded, garbage counted, commands
rate-limited per sender.

:class:`Intake` reads the link's UDP datagrams itself, at most :data:`DATAGRAMS_PER_TICK` per
tick (the rest wait in the socket's receive queue, of ``telemetry.receive_buffer_bytes`` as
the kernel grants it; what a full queue refuses the kernel drops, counted as ``dropped``), so
a flood never holds up the bridge.  A command the kernel dropped is lost as on any UDP link:
the ground station sends it again when its COMMAND_ACK does not come (MAVLink's command
protocol).  A datagram that does not start with a MAVLink magic byte
is counted as ``garbage`` without being parsed; any other is parsed on its own (a MAVLink
datagram holds whole messages, so bytes left over from a bad one never spoil the next), and
one that yields
no message, and is no signing rejection (:class:`bus.telemetry.link.SigningGuard` counts
those), is garbage too.  :class:`SenderBudget` is the per-sender token bucket of commands.
"""

from __future__ import annotations

import contextlib
import os
import socket
from dataclasses import dataclass, field

from bus.telemetry.link import mavlink

DATAGRAMS_PER_TICK = 2000
"""Most datagrams read per tick (of ``1 / telemetry.tick_hz``)."""
MAGIC = (mavlink.PROTOCOL_MARKER_V2, mavlink.PROTOCOL_MARKER_V1)
"""First byte of every MAVLink 2 and MAVLink 1 frame."""
COMMANDS_PER_S = 5.0
"""Commands (COMMAND_LONG, COMMAND_INT, PARAM_SET) each sender may send per second."""
COMMAND_BURST = 10
"""Commands a sender may send at once beyond that rate."""


def kernel_drops(sock: socket.socket) -> int | None:
    """Datagrams the kernel dropped for ``sock`` (its ``drops`` in ``/proc/net/udp``)."""
    try:
        inode = os.fstat(sock.fileno()).st_ino
    except OSError:
        return None
    return _udp_drops(lambda fields: int(fields[9]) == inode)


def port_drops(port: int) -> int | None:
    """Datagrams the kernel dropped for the UDP socket bound to local ``port``, seen from
    any process of the host (``None`` when there is none)."""
    return _udp_drops(lambda fields: int(fields[1].rsplit(":", 1)[1], 16) == port)


def _udp_drops(is_the_socket) -> int | None:
    """The ``drops`` of the first ``/proc/net/udp`` row whose fields ``is_the_socket``."""
    try:
        for table in ("/proc/net/udp", "/proc/net/udp6"):
            with open(table) as handle:
                for line in handle.readlines()[1:]:
                    fields = line.split()
                    if is_the_socket(fields):
                        return int(fields[-1])
    except (OSError, ValueError, IndexError):
        return None
    return None


@dataclass
class SenderBudget:
    """Token bucket per sender ``(system id, component id)``: :data:`COMMANDS_PER_S`, burst
    :data:`COMMAND_BURST`."""

    rate: float = COMMANDS_PER_S
    burst: float = COMMAND_BURST
    _buckets: dict[tuple[int, int], list[float]] = field(default_factory=dict)

    def allow(self, sender: tuple[int, int], now_s: float) -> bool:
        """Take one command's token; ``False`` when the sender is over its budget."""
        tokens, last = self._buckets.get(sender, (self.burst, now_s))
        tokens = min(self.burst, tokens + (now_s - last) * self.rate)
        allowed = tokens >= 1.0
        self._buckets[sender] = [tokens - 1.0 if allowed else tokens, now_s]
        return allowed


class Intake:
    """The ground station's messages of one tick (see the module).

    Parameters
    ----------
    link : pymavlink ``mavudp``
    guard : SigningGuard or None
    buffer_bytes : int
        Receive buffer asked for the link's socket (the kernel caps it at ``rmem_max``).

    Attributes
    ----------
    counts : dict of str to int
        ``datagrams`` read, ``garbage`` among them.
    """

    def __init__(self, link, guard, buffer_bytes: int) -> None:
        self.link, self.guard = link, guard
        self.counts = {"datagrams": 0, "garbage": 0}
        self._dropped: int | None = None  # the last figure read (kept once the link is closed)
        self.buffer_bytes: int | None = None
        with contextlib.suppress(OSError):  # the kernel's queue: bursts wait, not vanish
            link.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, buffer_bytes)
            self.buffer_bytes = link.port.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)

    def report(self) -> dict:
        """:attr:`counts`, ``dropped``: datagrams the kernel dropped on a full queue
        (``/proc/net/udp``, the last figure read; ``None`` where it cannot tell), and
        ``receive_buffer_bytes``: the queue the kernel granted (its own accounting, which
        counts each datagram's overhead too)."""
        dropped = kernel_drops(self.link.port)
        self._dropped = self._dropped if dropped is None else dropped
        return {**self.counts, "dropped": self._dropped,
                "receive_buffer_bytes": self.buffer_bytes}

    def take(self) -> list:
        """The messages of at most :data:`DATAGRAMS_PER_TICK` datagrams waiting now."""
        link, mav, counts = self.link, self.link.mav, self.counts
        messages = []
        for _ in range(DATAGRAMS_PER_TICK):
            data = link.recv()
            if not data:
                break
            counts["datagrams"] += 1
            if data[0] not in MAGIC:
                counts["garbage"] += 1
                continue
            rejected = self.guard.rejected() if self.guard else 0
            parsed = [m for m in (mav.parse_buffer(data) or []) if m.get_type() != "BAD_DATA"]
            mav.buf, mav.buf_index = bytearray(), 0  # nothing of this datagram carries over
            mav.expected_length = mavlink.HEADER_LEN_V1 + 2
            if not parsed and (self.guard is None or self.guard.rejected() == rejected):
                counts["garbage"] += 1
            for message in parsed:
                link.post_message(message)
            messages.extend(parsed)
        return messages
