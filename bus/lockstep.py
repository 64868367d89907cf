"""Lockstep protocol: deterministic step-by-step exchange over any :class:`Transport`.

One frame each way per step (plus one per extra sensor frame)::

    start    flight computer -> sync(kind=start)
             plant           -> sync(kind=reply), then the sensor frames of step 0
    step k   flight computer -> controls of step k          (its alive counter: c0 + k)
             plant           -> the sensor frames of step k+1 (alive counters: s0 + k + 1)
    stop     flight computer -> sync(kind=stop)

The step index of a request and of its answer is carried by the frames' own alive counters
(the catalog's 4-bit ``counter``), so the catalog, the DBC and recordings are unchanged and
a step costs one frame each way instead of a ``sync`` header plus a payload.  This is sound
because lockstep keeps at most one request in flight and both transports deliver in order:
any frame that is not the one awaited is a repetition of the last one, never a frame 16
steps old.

Retries re-send the *identical* frame (same bytes, same counter), so the receiving
:class:`FrameDecoder` flags a repetition as ``duplicated``.  The flight computer re-sends a
request whose answer did not arrive within ``timeout_s``, ``retries`` times, then raises
:class:`PeerSilentError` naming ``plant``, the frame and the step.  The plant answers a
repeated request (a ``duplicated`` ``controls`` frame: its answer was lost) by re-sending the
identical answer from its cache (the model is not stepped twice), refuses a request whose
counter skips one (:class:`BusError`: a request was lost *and* a later one sent, which
lockstep never does -- another flight computer is on the bus), and raises
:class:`PeerSilentError` naming ``flight_computer`` after ``peer_timeout_s`` without a
request.  No physics lives here.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping, Sequence

from bus.catalog import COUNTER_CYCLE, NODES, SYNC_KINDS, Catalog, merge_frames
from bus.codec import DecodedFrame, EncodedFrame, FrameDecoder, FrameEncoder, Rejection
from bus.errors import BusError, PeerSilentError
from bus.transport import Transport, now

_POLL_S = 0.05
_KIND_NAMES = {v: k for k, v in SYNC_KINDS.items()}


class _Endpoint:
    """What both sides share: encoder, decoder, sending frames, receiving the next one."""

    def __init__(self, transport: Transport, catalog: Catalog, node: str) -> None:
        self.transport = transport
        self.catalog = catalog
        self.encoder = FrameEncoder(catalog)
        self.decoder = FrameDecoder(catalog)
        self.node = NODES[node]

    def _sync(self, kind: str) -> EncodedFrame:
        return self.encoder.encode("sync", {"kind": SYNC_KINDS[kind], "node": self.node})

    def _send_all(self, frames: Sequence[EncodedFrame]) -> None:
        send = self.transport.send
        for frame in frames:
            send(frame)

    def _next_frame(self, deadline: float) -> DecodedFrame | Rejection | None:
        """The next decoded frame or rejection (``None`` once ``deadline`` passes).

        ``sync`` frames of our own node kind (another instance's traffic) are skipped.
        """
        recv, decode = self.transport.recv, self.decoder.decode
        while True:
            remaining = deadline - now()
            if remaining <= 0:
                return None
            received = recv(min(remaining, _POLL_S))
            if received is None:
                continue
            frame = decode(received.arbitration_id, received.data, received.timestamp)
            if (isinstance(frame, DecodedFrame) and frame.name == "sync"
                    and frame.values["node"] == self.node):
                continue  # our own kind of traffic from another instance: not for us
            return frame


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
        Its ``stats`` count what the plant's frames suffered (a repeated answer counts as
        ``duplicated``).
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
        self._expected: dict[str, int] | None = None  # counters of the next answer's frames
        self._next_step = 0

    def _silent(self, what: str, step: int, answer_step: int) -> PeerSilentError:
        frames = "+".join(self.sensor_frames)
        return PeerSilentError(
            f"lockstep: plant went silent: no {frames!r} answer to the {what} for step {step} "
            f"after {self.retries + 1} attempts of {self.timeout_s} s "
            f"(frame {frames}, step {answer_step})"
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
        header_seen = False
        parts: dict[str, DecodedFrame] = {}
        for attempt in range(self.retries + 1):
            if attempt:
                self.retries_used += 1
            self.transport.send(self._sync("start"))  # a fresh counter: never a duplicate
            deadline = now() + self.timeout_s
            while True:
                frame = self._next_frame(deadline)
                if frame is None:
                    break
                if not isinstance(frame, DecodedFrame):
                    continue
                if frame.name == "sync":
                    if frame.values["kind"] == SYNC_KINDS["reply"]:
                        header_seen, parts = True, {}
                elif header_seen and frame.name in self.sensor_frames:
                    parts[frame.name] = frame
                    if len(parts) == len(self.sensor_frames):
                        self._expected = {n: (f.counter + 1) % COUNTER_CYCLE
                                          for n, f in parts.items()}
                        self._next_step = 0
                        return merge_frames(self.sensor_frames,
                                            {n: f.values for n, f in parts.items()})
        raise self._silent("start", 0, 0)

    def exchange(self, k: int, controls: Mapping[str, float],
                 meanwhile: Callable[[], object] | None = None) -> dict:
        """Send the controls of step ``k``; return the plant's sensor values of step ``k+1``.

        Parameters
        ----------
        k : int
            Step index (0, 1, 2, ... with no gaps).
        controls : mapping of str to float
            ``elevator_rad``, ``flap_rad`` (deviations from trim) and ``throttle`` (0..1).
        meanwhile : callable, optional
            Called once right after the request is sent, before waiting for the answer:
            work that need not delay the plant (writing the records of step ``k``) then runs
            while the plant integrates.

        Returns
        -------
        dict of str to float
            The decoded (quantized) signals of every configured sensor frame.

        Raises
        ------
        PeerSilentError
            The plant did not answer after the retries (names side, frame and step).
        BusError
            No :meth:`start` yet, or ``k`` is not the step after the previous one.
        """
        expected = self._expected
        if expected is None:
            raise BusError("lockstep: exchange before the start handshake")
        if k != self._next_step:
            raise BusError(f"lockstep: exchange for step {k} after step {self._next_step - 1}; "
                           f"steps must follow one another")
        request = self.encoder.encode("controls", controls)  # re-sent as is: same counter
        names = self.sensor_frames
        parts: dict[str, dict] = {}
        send = self.transport.send
        for attempt in range(self.retries + 1):
            if attempt:
                self.retries_used += 1
            send(request)
            if meanwhile is not None:
                meanwhile()
                meanwhile = None
            deadline = now() + self.timeout_s
            while True:
                frame = self._next_frame(deadline)
                if frame is None:
                    break
                # a repeated answer is a Rejection ("duplicated"); anything else not awaited
                # (a stale handshake reply, a foreign counter) is skipped as well
                if frame.__class__ is DecodedFrame and frame.name in names \
                        and frame.counter == expected[frame.name]:
                    parts[frame.name] = frame.values
                    if len(parts) == len(names):
                        for name in names:
                            expected[name] = (expected[name] + 1) % COUNTER_CYCLE
                        self._next_step = k + 1
                        return frame.values if len(names) == 1 else merge_frames(names, parts)
        raise self._silent("request", k, k + 1)

    def stop(self, repeats: int = 3) -> None:
        """Tell the plant the run is over (sent a few times; no answer awaited)."""
        for _ in range(repeats):
            self.transport.send(self._sync("stop"))


class LockstepServer(_Endpoint):
    """The plant's side.

    Parameters
    ----------
    transport : Transport
    catalog : Catalog
    sensor_frames : sequence of str
        Frames of each answer; the values returned by ``on_controls`` must cover them.
    peer_timeout_s : float
        Silence of the flight computer that ends the run with :class:`PeerSilentError`.
    start_timeout_s : float or None
        The wait for its start handshake (``None``: ``peer_timeout_s``; ``math.inf`` under
        ``rig up``, which bounds the flight computer's start from its process's start).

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
        start_timeout_s: float | None = None,
    ) -> None:
        super().__init__(transport, catalog, "plant")
        self.sensor_frames = tuple(sensor_frames)
        self.peer_timeout_s = peer_timeout_s
        self.start_timeout_s = peer_timeout_s if start_timeout_s is None else start_timeout_s
        self.steps = 0
        self.repeats = 0

    def _answer(self, sensors: Mapping[str, float]) -> list[EncodedFrame]:
        encode = self.encoder.encode
        return [encode(name, sensors) for name in self.sensor_frames]

    def serve(
        self,
        on_controls: Callable[[int, dict], Mapping[str, float]],
        initial_sensors: Mapping[str, float],
        stop: threading.Event | None = None,
        after_answer: Callable[[int], object] | None = None,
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
        after_answer : callable (k) -> object, optional
            Called once the answer to step ``k`` is sent: work that need not delay the flight
            computer (the records of step ``k``) then runs while it computes.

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
        answered: int | None = None  # step of the cached answer (0 after start)
        cached: list[EncodedFrame] = []
        expected: int | None = None  # alive counter of the next request
        last_heard = now()
        send_all = self._send_all
        while stop is None or not stop.is_set():
            silence_s = self.start_timeout_s if answered is None else self.peer_timeout_s
            frame = self._next_frame(min(now() + _POLL_S * 2, last_heard + silence_s))
            if frame is None:
                if now() - last_heard >= silence_s:
                    waited = 0 if answered is None else answered
                    raise PeerSilentError(
                        f"lockstep: flight_computer went silent: no 'controls' request for "
                        f"step {waited} within {silence_s} s "
                        f"(frame 'controls', step {waited})"
                    )
                continue
            name = frame.name
            if frame.__class__ is DecodedFrame:
                if name == "controls":
                    if answered is None:
                        continue  # no handshake yet: not a request of this run
                    last_heard = now()
                    if expected is not None and frame.counter != expected:
                        raise BusError(
                            f"lockstep: flight computer's request after step {answered} has "
                            f"alive counter {frame.counter}, expected {expected}: a request "
                            f"was skipped (steps must follow one another)"
                        )
                    expected = (frame.counter + 1) % COUNTER_CYCLE
                    cached = self._answer(on_controls(answered, frame.values))
                    answered += 1
                    self.steps += 1
                    send_all(cached)
                    if after_answer is not None:
                        after_answer(answered - 1)
                elif name == "sync":
                    last_heard = now()
                    kind = _KIND_NAMES.get(frame.values["kind"])
                    if kind == "stop":
                        break
                    if kind != "start":
                        continue
                    if answered is None:
                        answered = 0
                        cached = [self._sync("reply"), *self._answer(initial_sensors)]
                    elif answered != 0:
                        continue  # a stale handshake during the run
                    else:
                        self.repeats += 1  # our answer to the start was lost
                    send_all(cached)
            elif name == "controls" and frame.kind == "duplicated" and answered:
                last_heard = now()
                self.repeats += 1  # the request again: our answer was lost, say it again
                send_all(cached)
        return self.steps
