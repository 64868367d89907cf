"""The transport interface: send a frame, receive one with a timeout, close.

A backend subclasses :class:`Transport`, implements the private hooks ``_send``, ``_recv``
and ``_close`` (and optionally ``_connected``) and the constructor :meth:`Transport.from_config`,
in the manner of python-can's ``BusABC``.  This module imports no backend: they are named in
:data:`bus.backends.BACKENDS` and loaded only when chosen (:func:`bus.backends.open_transport`).
"""

from __future__ import annotations

import importlib
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

from bus.errors import BusError

if TYPE_CHECKING:
    from bus.recording import BusRecorder
    from config.bus_schema import BusConfig

ROLES = ("plant", "flight_computer", "monitor", "telemetry")
"""Who opens a transport: the plant listens, the others connect (on Zenoh the telemetry
bridge connects as a client, so the plant's session routes the flight computer's frames to
it and its set points to the flight computer)."""


class FrameLike(Protocol):
    """Anything with an arbitration id and data bytes (``EncodedFrame``, ``ReceivedFrame``)."""

    arbitration_id: int
    data: bytes


@dataclass(frozen=True, slots=True)
class ReceivedFrame:
    """A frame as it came off the wire.

    Attributes
    ----------
    arbitration_id : int
    data : bytes
    timestamp : float
        Reception time in seconds of :func:`time.monotonic`, taken as soon as the backend
        delivered the frame to Python (Zenoh: when ``recv`` takes it from the subscriber's
        channel, so a frame that waited in the channel carries the time it was taken).
    """

    arbitration_id: int
    data: bytes
    timestamp: float


def now() -> float:
    """The transports' clock: monotonic seconds."""
    return time.monotonic()


class Transport(ABC):
    """One endpoint on the bus.

    Parameters
    ----------
    recorder : BusRecorder or None
        If given, every frame sent and received is written to it.

    Notes
    -----
    Use it as a context manager; :meth:`close` is idempotent.  Not thread-safe for
    concurrent ``recv`` calls; one thread may send while another receives.
    """

    name = "transport"

    @classmethod
    def from_config(
        cls, bus_config: BusConfig, role: str, recorder: BusRecorder | None = None
    ) -> Transport:
        """Open the endpoint of ``role`` (one of :data:`ROLES`) that ``bus_config`` describes."""
        raise NotImplementedError(f"{cls.__name__} cannot be opened from a config")

    def __init__(self, recorder: BusRecorder | None = None) -> None:
        self.recorder = recorder
        self.closed = False
        self.sent_counts: dict[int, int] = {}
        """Frames sent so far, per arbitration id (the soak's accounting starts here)."""

    # -- public API -------------------------------------------------------------------------
    def send(self, frame: FrameLike) -> None:
        """Send one frame.

        Raises
        ------
        BusError
            The transport is closed or the backend failed.
        """
        if self.closed:
            raise BusError(f"{self.name}: send on a closed transport")
        data = bytes(frame.data)
        stamp = now()  # when the frame was handed over: never after a receiver has it
        try:
            self._send(frame.arbitration_id, data)
        except BusError:
            raise
        except Exception as exc:
            raise BusError(
                f"{self.name}: send of 0x{frame.arbitration_id:X} failed: {exc}"
            ) from exc
        self.sent_counts[frame.arbitration_id] = self.sent_counts.get(frame.arbitration_id, 0) + 1
        if self.recorder is not None:
            self.recorder.write(frame.arbitration_id, data, stamp, is_rx=False)

    def recv(self, timeout: float | None = None) -> ReceivedFrame | None:
        """Wait up to ``timeout`` seconds (``None``: forever) for the next frame.

        Returns
        -------
        ReceivedFrame or None
            ``None`` if nothing arrived in time.
        """
        if self.closed:
            raise BusError(f"{self.name}: recv on a closed transport")
        frame = self._recv(timeout)
        if frame is not None and self.recorder is not None:
            self.recorder.write(frame.arbitration_id, frame.data, frame.timestamp, is_rx=True)
        return frame

    def wait_connected(self, timeout: float) -> bool:
        """Wait until the backend reports a link to at least one peer (if it can tell)."""
        deadline = now() + timeout
        while True:
            if self._connected():
                return True
            if now() >= deadline:
                return False
            time.sleep(0.01)

    def close(self) -> None:
        """Release the backend (idempotent)."""
        if not self.closed:
            self.closed = True
            self._close()

    def __enter__(self) -> Transport:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # -- hooks ------------------------------------------------------------------------------
    @abstractmethod
    def _send(self, arbitration_id: int, data: bytes) -> None:
        """Put one frame on the wire."""

    @abstractmethod
    def _recv(self, timeout: float | None) -> ReceivedFrame | None:
        """Return the next frame, or ``None`` after ``timeout``."""

    @abstractmethod
    def _close(self) -> None:
        """Release resources."""

    def _connected(self) -> bool:
        """Whether a peer is linked; backends that cannot tell say ``True``."""
        return True


def sent_frames(transport: Transport | None) -> dict[str, int]:
    """``{"0x110": n, ...}``: the frames a transport sent, per identifier (status files)."""
    if transport is None:
        return {}
    return {f"0x{i:03X}": n for i, n in sorted(transport.sent_counts.items())}


def load_driver(module: str, transport: str, package: str):
    """The driver ``module`` of transport ``transport``, imported when that transport is
    chosen (:class:`BusError` naming the ``package`` to install if it is missing)."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise BusError(f"bus.transport {transport!r} needs the {package} package") from exc
