"""Zenoh transport: the catalog's frames as Zenoh samples, peer to peer, no scouting.

Each frame is published under ``<key_prefix>/<rig_id>/<frame>`` with a payload of the
2-byte big-endian arbitration id followed by exactly the CAN data bytes, so a Zenoh
recording and a CAN recording are bit-identical.
"""

from __future__ import annotations

import json
import queue
from typing import TYPE_CHECKING

from bus.transport import ReceivedFrame, Transport, now
from config.errors import BusError

if TYPE_CHECKING:
    from bus.recording import BusRecorder
    from config.bus_schema import BusConfig, ZenohSettings

ID_BYTES = 2


def _zenoh():
    try:
        import zenoh
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise BusError("bus.transport 'zenoh' needs the eclipse-zenoh package") from exc
    return zenoh


def session_config(settings: ZenohSettings, role: str):
    """The ``zenoh.Config`` of one role: peer mode, multicast scouting off, explicit endpoints.

    The plant listens on ``settings.listen``; every other role connects to
    ``settings.connect`` (and listens nowhere).
    """
    zenoh = _zenoh()
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("peer"))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    if role == "plant":
        conf.insert_json5("listen/endpoints", json.dumps(list(settings.listen)))
        conf.insert_json5("connect/endpoints", "[]")
    else:
        conf.insert_json5("listen/endpoints", "[]")
        conf.insert_json5("connect/endpoints", json.dumps(list(settings.connect)))
    conf.insert_json5("transport/unicast/lowlatency", json.dumps(settings.lowlatency))
    conf.insert_json5("transport/unicast/qos/enabled", json.dumps(settings.qos_enabled))
    return conf


def key_expression(key_prefix: str, rig_id: str, frame: str) -> str:
    """Key expression of one frame: ``<key_prefix>/<rig_id>/<frame>``."""
    return f"{key_prefix}/{rig_id}/{frame}"


class ZenohTransport(Transport):
    """Frames over a Zenoh peer session.

    Parameters
    ----------
    settings : ZenohSettings
    rig_id : str
    role : str
        ``plant`` listens, any other role connects.
    frame_names : dict of int to str
        Arbitration id -> frame name (key expression of each id); unknown ids are published
        under ``id_<hex>`` so fault injection still reaches the peer.
    recorder : BusRecorder or None
    """

    name = "zenoh"

    def __init__(
        self,
        settings: ZenohSettings,
        rig_id: str,
        role: str,
        frame_names: dict[int, str],
        recorder: BusRecorder | None = None,
    ) -> None:
        super().__init__(recorder)
        zenoh = _zenoh()
        self._settings = settings
        self._prefix = f"{settings.key_prefix}/{rig_id}"
        self._frame_names = dict(frame_names)
        self._queue: queue.SimpleQueue[ReceivedFrame] = queue.SimpleQueue()
        try:
            self._session = zenoh.open(session_config(settings, role))
        except Exception as exc:
            raise BusError(f"zenoh: cannot open a {role} session ({settings}): {exc}") from exc
        self._publishers: dict[int, object] = {}
        self._subscriber = self._session.declare_subscriber(
            f"{self._prefix}/**", self._on_sample, allowed_origin=zenoh.Locality.REMOTE
        )

    @classmethod
    def from_config(
        cls, bus_config: BusConfig, role: str, recorder: BusRecorder | None = None
    ) -> ZenohTransport:
        """Open the transport of ``role`` as ``bus_config`` describes it."""
        from bus.catalog import Catalog

        names = {f.frame_id: f.name for f in Catalog.from_config(bus_config).frames.values()}
        return cls(bus_config.zenoh, bus_config.rig_id, role, names, recorder=recorder)

    def _on_sample(self, sample) -> None:
        stamp = now()
        payload = sample.payload.to_bytes()
        if len(payload) < ID_BYTES:
            return
        self._queue.put(
            ReceivedFrame(int.from_bytes(payload[:ID_BYTES], "big"), payload[ID_BYTES:], stamp)
        )

    def _publisher(self, arbitration_id: int):
        publisher = self._publishers.get(arbitration_id)
        if publisher is None:
            frame = self._frame_names.get(arbitration_id, f"id_{arbitration_id:03x}")
            publisher = self._session.declare_publisher(
                f"{self._prefix}/{frame}", express=self._settings.express
            )
            self._publishers[arbitration_id] = publisher
        return publisher

    def _send(self, arbitration_id: int, data: bytes) -> None:
        self._publisher(arbitration_id).put(arbitration_id.to_bytes(ID_BYTES, "big") + data)

    def _recv(self, timeout: float | None) -> ReceivedFrame | None:
        try:
            return self._queue.get(timeout=timeout)
        except queue.Empty:
            return None

    def _connected(self) -> bool:
        return bool(list(self._session.info.peers_zid()))

    def _close(self) -> None:
        try:
            self._subscriber.undeclare()
            for publisher in self._publishers.values():
                publisher.undeclare()
        finally:
            self._session.close()
