"""Lockstep protocol: deterministic step-by-step exchange over any :class:`Transport`.

The flight computer sends a *request* for step ``k`` (a ``sync`` frame with ``kind=request``,
``step=k``, followed by the ``controls`` frame); the plant integrates to ``(k+1) T`` and
answers with a *reply* (``sync`` with ``kind=reply``, ``step=k+1``, followed by the sensor
frames).  A ``start`` request is answered with the sensors of step 0; ``stop`` ends the
plant's loop.  A ``sync`` header resets the receiver's collection, so a lost frame never
pairs the wrong payload with a step.

The flight computer re-sends a request whose answer did not arrive within ``timeout_s``,
``retries`` times, then raises :class:`PeerSilentError` naming ``plant``, the frame and the
step.  The plant answers a repeated request from its cache (the model is not stepped twice),
and raises :class:`PeerSilentError` naming ``flight_computer`` after ``peer_timeout_s``
without a request.  No physics lives here.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

from bus.catalog import NODES, SYNC_KINDS, Catalog
from bus.codec import DecodedFrame, FrameDecoder, FrameEncoder
from bus.transport import Transport, now
from config.errors import BusError, PeerSilentError

_POLL_S = 0.05
_KIND_NAMES = {v: k for k, v in SYNC_KINDS.items()}


@dataclass
class _Assembler:
    """Collects the payload frames that follow a ``sync`` header."""

    payload_frames: tuple[str, ...]
    header: dict | None = None
    parts: dict[str, dict] = field(default_factory=dict)

    def feed(self, frame: DecodedFrame) -> tuple[dict, dict] | None:
        """Add a frame; return ``(header, merged payload)`` once a message is complete."""
        if frame.name == "sync":
            self.header = frame.values
            self.parts = {}
            if SYNC_KINDS["stop"] == self.header["kind"] or not self.payload_frames:
                return self.header, {}
            if self.header["kind"] == SYNC_KINDS["start"]:
                return self.header, {}
            return None
        if self.header is None or frame.name not in self.payload_frames:
            return None
        self.parts[frame.name] = frame.values
        if len(self.parts) == len(self.payload_frames):
            merged: dict = {}
            for name in self.payload_frames:
                merged.update(self.parts[name])
            header, self.header, self.parts = self.header, None, {}
            return header, merged
        return None


class _Endpoint:
    """What both sides share: encoder, decoder, and sending a header plus payload frames."""

    def __init__(self, transport: Transport, catalog: Catalog, node: str) -> None:
        self.transport = transport
        self.catalog = catalog
        self.encoder = FrameEncoder(catalog)
        self.decoder = FrameDecoder(catalog)
        self.node = NODES[node]

    def _send_message(self, kind: str, step: int, payload: Mapping[str, Mapping]) -> None:
        header = {"step": step, "kind": SYNC_KINDS[kind], "node": self.node}
        self.transport.send(self.encoder.encode("sync", header))
        for frame_name, values in payload.items():
            self.transport.send(self.encoder.encode(frame_name, values))

    def _next_message(self, assembler: _Assembler, deadline: float) -> tuple[dict, dict] | None:
        """Receive until a complete message arrives or ``deadline`` (monotonic s) passes."""
        while True:
            remaining = deadline - now()
            if remaining <= 0:
                return None
            received = self.transport.recv(min(remaining, _POLL_S))
            if received is None:
                continue
            frame = self.decoder.decode(
                received.arbitration_id, received.data, received.timestamp
            )
            if isinstance(frame, DecodedFrame):
                if frame.name == "sync" and frame.values["node"] == self.node:
                    continue  # our own kind of traffic from another instance: not for us
                message = assembler.feed(frame)
                if message is not None:
                    return message


class LockstepClient(_Endpoint):
    """The flight computer's side.

    Parameters
    ----------
    transport : Transport
    catalog : Catalog
    sensor_frames : sequence of str
        Frames the plant answers with (``["sensors"]``, or with ``"sensors_aux"``).
    timeout_s : float
        Wait for one answer before re-sending the request.
    retries : int
        Re-sends before :class:`PeerSilentError`.

    Attributes
    ----------
    retries_used : int
        Requests re-sent so far (a recovered loss shows here).
    decoder : FrameDecoder
        Its ``stats`` count what the plant's frames suffered.
    """

    def __init__(
        self,
        transport: Transport,
        catalog: Catalog,
        sensor_frames: Sequence[str] = ("sensors",),
        timeout_s: float = 0.25,
        retries: int = 8,
    ) -> None:
        super().__init__(transport, catalog, "flight_computer")
        self.sensor_frames = tuple(sensor_frames)
        self.timeout_s = timeout_s
        self.retries = retries
        self.retries_used = 0
        self._assembler = _Assembler(self.sensor_frames)

    @classmethod
    def from_config(cls, transport: Transport, catalog: Catalog, bus_config) -> LockstepClient:
        """A client with ``bus.lockstep``'s frames, timeout and retries."""
        ls = bus_config.lockstep
        return cls(transport, catalog, ls.sensor_frames, ls.timeout_s, ls.retries)

    def _transact(
        self, kind: str, step: int, answer_step: int, payload: Mapping[str, Mapping]
    ) -> dict:
        what = f"{'/'.join(self.sensor_frames)} of step {answer_step}"
        for attempt in range(self.retries + 1):
            if attempt:
                self.retries_used += 1
            self._send_message(kind, step, payload)
            deadline = now() + self.timeout_s
            while True:
                message = self._next_message(self._assembler, deadline)
                if message is None:
                    break
                header, values = message
                if header["kind"] == SYNC_KINDS["reply"] and header["step"] == answer_step:
                    return values
        raise PeerSilentError(
            f"lockstep: plant went silent: no {what!r} answer to the {kind} for step {step} "
            f"after {self.retries + 1} attempts of {self.timeout_s} s "
            f"(frame 'sync'+{'+'.join(self.sensor_frames)}, step {answer_step})"
        )

    def start(self, connect_timeout_s: float = 30.0) -> dict:
        """Handshake: wait for a link to the plant, then return its sensor values of step 0.

        Parameters
        ----------
        connect_timeout_s : float
            How long the plant may take to come up (transports that can tell).

        Raises
        ------
        PeerSilentError
            No link within ``connect_timeout_s``, or the plant never answered.
        """
        if not self.transport.wait_connected(connect_timeout_s):
            raise PeerSilentError(
                f"lockstep: plant went silent: no link on {self.transport.name} within "
                f"{connect_timeout_s} s (frame 'sync' start, step 0)"
            )
        return self._transact("start", 0, 0, {})

    def exchange(self, k: int, controls: Mapping[str, float]) -> dict:
        """Send the controls of step ``k``; return the plant's sensor values of step ``k+1``.

        Parameters
        ----------
        k : int
            Step index (0, 1, 2, ... with no gaps).
        controls : mapping of str to float
            ``elevator_rad``, ``flap_rad`` (deviations from trim) and ``throttle`` (0..1).

        Returns
        -------
        dict of str to float
            The decoded (quantized) signals of every configured sensor frame.

        Raises
        ------
        PeerSilentError
            The plant did not answer after the retries (names side, frame and step).
        """
        return self._transact("request", k, k + 1, {"controls": controls})

    def stop(self, repeats: int = 3) -> None:
        """Tell the plant the run is over (sent a few times; no answer awaited)."""
        for _ in range(repeats):
            self._send_message("stop", 0, {})


class LockstepServer(_Endpoint):
    """The plant's side.

    Parameters
    ----------
    transport : Transport
    catalog : Catalog
    sensor_frames : sequence of str
        Frames of each answer; the values returned by ``on_controls`` must cover them.
    peer_timeout_s : float
        Silence of the flight computer (also before its first request) that ends the run
        with :class:`PeerSilentError`.

    Attributes
    ----------
    steps : int
        Steps answered (``on_controls`` calls).
    repeats : int
        Requests answered again from the cache.
    """

    def __init__(
        self,
        transport: Transport,
        catalog: Catalog,
        sensor_frames: Sequence[str] = ("sensors",),
        peer_timeout_s: float = 10.0,
    ) -> None:
        super().__init__(transport, catalog, "plant")
        self.sensor_frames = tuple(sensor_frames)
        self.peer_timeout_s = peer_timeout_s
        self.steps = 0
        self.repeats = 0
        self._assembler = _Assembler(("controls",))

    @classmethod
    def from_config(cls, transport: Transport, catalog: Catalog, bus_config) -> LockstepServer:
        """A server with ``bus.lockstep``'s frames and peer timeout."""
        ls = bus_config.lockstep
        return cls(transport, catalog, ls.sensor_frames, ls.peer_timeout_s)

    def _reply(self, step: int, sensors: Mapping[str, float]) -> None:
        payload = {name: sensors for name in self.sensor_frames}
        self._send_message("reply", step, payload)

    def serve(
        self,
        on_controls: Callable[[int, dict], Mapping[str, float]],
        initial_sensors: Mapping[str, float],
        stop: threading.Event | None = None,
    ) -> int:
        """Answer requests until the flight computer says stop or ``stop`` is set.

        Parameters
        ----------
        on_controls : callable (k, controls) -> sensors
            Integrate from ``k T`` to ``(k+1) T`` under ``controls`` (decoded, quantized) and
            return the sensor values of step ``k+1`` (physical, unquantized).
        initial_sensors : mapping
            Sensor values of step 0 (answer to the ``start`` handshake).
        stop : threading.Event or None

        Returns
        -------
        int
            Number of steps served.

        Raises
        ------
        PeerSilentError
            No request for ``peer_timeout_s`` (names ``flight_computer``, the frame, the step).
        BusError
            The flight computer skipped a step (determinism would be lost).
        """
        answered_step: int | None = None  # step of the cached answer (0 after start)
        cached: Mapping[str, float] | None = None
        last_heard = now()
        while stop is None or not stop.is_set():
            message = self._next_message(self._assembler, min(now() + _POLL_S * 2,
                                                              last_heard + self.peer_timeout_s))
            if message is None:
                if now() - last_heard >= self.peer_timeout_s:
                    expected = 0 if answered_step is None else answered_step
                    raise PeerSilentError(
                        f"lockstep: flight_computer went silent: no 'sync'+'controls' request "
                        f"for step {expected} within {self.peer_timeout_s} s "
                        f"(frame 'controls', step {expected})"
                    )
                continue
            last_heard = now()
            header, controls = message
            kind = _KIND_NAMES.get(header["kind"])
            step = int(header["step"])
            if kind == "stop":
                break
            if kind == "start":
                answer = 0
                if answered_step is None:
                    answered_step, cached = 0, dict(initial_sensors)
                elif answered_step != 0:
                    continue  # a stale handshake during the run
                else:
                    self.repeats += 1
            elif kind == "request":
                answer = step + 1
                if answer == answered_step:
                    self.repeats += 1  # our answer was lost: say it again, same values
                elif answered_step is None or answer == answered_step + 1:
                    cached = dict(on_controls(step, controls))
                    answered_step = answer
                    self.steps += 1
                elif answer <= answered_step:
                    continue  # a stale retry overtaken by later steps
                else:
                    raise BusError(
                        f"lockstep: flight computer jumped to step {step} after step "
                        f"{answered_step - 1}; steps must follow one another"
                    )
            else:
                continue
            self._reply(answer, cached)
        return self.steps
