"""The MAVLink 2 side of the bridge: the pymavlink connection, its signing key and counters.

The key comes from ``telemetry.signing.key_file`` or the environment variable
``telemetry.signing.key_env``: 64 hex digits are the 32-byte key itself, anything else is a
passphrase hashed with SHA-256 (what MAVProxy's ``signing setup PASSPHRASE`` does).  With a
key the bridge signs everything it sends and accepts only correctly signed messages;
:class:`SigningGuard` tells the rejections apart (unsigned, bad signature, replayed).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from config.errors import ConfigError
from config.telemetry_schema import SigningSettings

os.environ["MAVLINK20"] = "1"  # before pymavlink is imported: MAVLink 2 framing
from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink
"""The dialect module (common via ardupilotmega): message classes and enums."""


def key_from_text(text: str) -> bytes:
    """32-byte key: 64 hex digits as they are, otherwise SHA-256 of the passphrase."""
    text = text.strip()
    if not text:
        raise ConfigError("telemetry.signing: the key is empty")
    try:
        key = bytes.fromhex(text)
        if len(key) == 32:
            return key
    except ValueError:
        pass
    return hashlib.sha256(text.encode()).digest()


def load_key(settings: SigningSettings) -> tuple[bytes | None, str]:
    """The signing key and where it came from (``None, reason`` when there is none)."""
    if settings.key_file:
        path = Path(settings.key_file).expanduser()
        try:
            return key_from_text(path.read_text()), f"file {path}"
        except OSError as exc:
            raise ConfigError(f"telemetry.signing.key_file {path}: cannot read it "
                              f"({exc.strerror})") from None
    if settings.key_env and os.environ.get(settings.key_env):
        return key_from_text(os.environ[settings.key_env]), f"environment {settings.key_env}"
    return None, "no key (telemetry.signing.key_file / key_env unset)"


class SigningGuard:
    """Counts what the signing check rejects, by kind, around pymavlink's own check.

    pymavlink rejects a message that is unsigned, wrongly signed or replayed (timestamp not
    newer than the last of its stream) with a ``BAD_DATA``; this wraps
    ``MAVLink.check_signature`` and the unsigned callback to say which it was.
    """

    def __init__(self, mav, key: bytes, link_id: int) -> None:
        self.counts = {"accepted": 0, "unsigned": 0, "bad_signature": 0, "replayed": 0}
        self.last_rejected: str | None = None
        self._failed: str | None = None
        self._mav = mav
        original = mav.check_signature

        def check(msgbuf, src_system, src_component):
            link = msgbuf[-13]
            stamp = int.from_bytes(bytes(msgbuf[-12:-6]), "little")
            last = mav.signing.stream_timestamps.get((link, src_system, src_component))
            ok = original(msgbuf, src_system, src_component)
            self._failed = None if ok else (
                "replayed" if last is not None and stamp <= last else "bad_signature")
            if ok:
                self.counts["accepted"] += 1
            return ok

        mav.check_signature = check
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = link_id
        mav.signing.allow_unsigned_callback = self._reject
        mav.signing.timestamp = _signing_timestamp()

    def _reject(self, _mav, msg_id: int) -> bool:
        kind = self._failed or "unsigned"
        self._failed = None
        self.counts[kind] += 1
        self.last_rejected = f"{kind} message id {msg_id}"
        return False

    def rejected(self) -> int:
        """Messages rejected so far."""
        return self.counts["unsigned"] + self.counts["bad_signature"] + self.counts["replayed"]


def _signing_timestamp() -> int:
    """MAVLink signing time: 10 µs units since 2015-01-01 (as pymavlink's ``setup_signing``)."""
    import time

    return int((max(time.time(), 1420070400) - 1420070400) * 100_000)


def open_link(address: str, system_id: int, component_id: int):
    """The pymavlink connection to the ground station (MAVLink 2)."""
    try:
        link = mavutil.mavlink_connection(address, source_system=system_id,
                                          source_component=component_id, dialect="common")
    except Exception as exc:  # pymavlink raises plain exceptions for bad addresses
        raise ConfigError(f"telemetry.gcs {address!r}: cannot open it ({exc})") from None
    link.mav.WIRE_PROTOCOL_VERSION = "2.0"
    return link
