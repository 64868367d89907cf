"""CAN transport on python-can: ``socketcan`` (kernel), ``remote`` (python-can-remote hub),
``virtual`` (in-process).  Classic frames, 11-bit identifiers."""

from __future__ import annotations

import socket
from typing import TYPE_CHECKING

from bus.errors import BusError
from bus.transport import ReceivedFrame, Transport, load_driver, now

if TYPE_CHECKING:
    import can

    from bus.recording import BusRecorder
    from config.bus_schema import BusConfig, CanSettings


def _can():
    return load_driver("can", "can", "python-can")


def socketcan_available() -> tuple[bool, str]:
    """Whether the kernel supports AF_CAN, with the reason when it does not."""
    family = getattr(socket, "AF_CAN", None)
    if family is None:
        return False, "this Python has no socket.AF_CAN (not Linux)"
    try:
        socket.socket(family, socket.SOCK_RAW, socket.CAN_RAW).close()
    except OSError as exc:
        return False, f"the kernel lacks SocketCAN (AF_CAN): {exc}"
    return True, ""


def hub_url(host: str, port: int) -> str:
    """Channel string of a python-can-remote hub."""
    return f"ws://{host}:{port}/"


def bus_kwargs(settings: CanSettings) -> dict:
    """Arguments of ``can.Bus`` for the configured interface."""
    if settings.interface == "remote":
        return {
            "interface": "remote",
            "channel": hub_url(settings.hub_host, settings.hub_port),
            "receive_own_messages": False,
        }
    return {"interface": settings.interface, "channel": settings.channel}


class CanTransport(Transport):
    """Frames over a python-can bus.

    Parameters
    ----------
    bus : can.BusABC
        An open python-can bus; closed with the transport.
    recorder : BusRecorder or None
    """

    name = "can"

    def __init__(self, bus: can.BusABC, recorder: BusRecorder | None = None) -> None:
        super().__init__(recorder)
        self._can = _can()
        self._bus = bus
        self.name = f"can/{bus.channel_info}"

    @classmethod
    def open(cls, settings: CanSettings, recorder: BusRecorder | None = None) -> CanTransport:
        """Open ``settings.interface`` (``socketcan`` is refused with the reason if absent)."""
        can = _can()
        if settings.interface == "socketcan":
            ok, reason = socketcan_available()
            if not ok:
                raise BusError(f"bus.can.interface 'socketcan': {reason}; use 'remote'")
        kwargs = bus_kwargs(settings)
        try:
            bus = can.Bus(**kwargs)
        except Exception as exc:
            raise BusError(f"bus.can: cannot open {kwargs}: {exc}") from exc
        return cls(bus, recorder=recorder)

    @classmethod
    def from_config(
        cls, bus_config: BusConfig, role: str, recorder: BusRecorder | None = None
    ) -> CanTransport:
        """Open the CAN transport described by ``bus_config.can`` (the role does not matter)."""
        del role
        return cls.open(bus_config.can, recorder=recorder)

    def _send(self, arbitration_id: int, data: bytes) -> None:
        message = self._can.Message(
            arbitration_id=arbitration_id, data=data, is_extended_id=False
        )
        self._bus.send(message, timeout=1.0)

    def _recv(self, timeout: float | None) -> ReceivedFrame | None:
        deadline = None if timeout is None else now() + timeout
        while True:
            remaining = None if deadline is None else max(0.0, deadline - now())
            message = self._bus.recv(remaining)
            if message is None:
                return None
            if not (message.is_error_frame or message.is_remote_frame):
                return ReceivedFrame(message.arbitration_id, bytes(message.data), now())
            if deadline is not None and now() >= deadline:
                return None

    def _close(self) -> None:
        self._bus.shutdown()
