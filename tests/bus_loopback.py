"""Bus loopback helpers of the tests and benchmarks: loopback configs, echo peers, fault injection.

A plain test-support module (not installed; the rig never imports it).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

from bus.errors import BusError
from bus.ports import free_port
from bus.transport import FrameLike, ReceivedFrame, Transport, now
from config.bus_schema import BusConfig, CanSettings, ZenohSettings
from tests.echo_peer import PING_ID, QUIT_ID
from tests.rig_cli import REPO


def zenoh_config(port: int | None = None, **fields) -> BusConfig:
    """A Zenoh :class:`BusConfig` on ``tcp/127.0.0.1:<port>`` (a free port by default)."""
    endpoint = f"tcp/127.0.0.1:{port or free_port()}"
    return BusConfig(
        transport="zenoh", zenoh=ZenohSettings(listen=[endpoint], connect=[endpoint]), **fields
    )


def can_config(hub_port: int, **fields) -> BusConfig:
    """A CAN :class:`BusConfig` on a python-can-remote hub at ``127.0.0.1:<hub_port>``."""
    return BusConfig(
        transport="can", can=CanSettings(interface="remote", hub_port=hub_port), **fields
    )


def python_command(code: str, *args: str) -> list[str]:
    """Command line running ``code`` with this interpreter, ``sys.argv[1:] = args``."""
    return [sys.executable, "-c", code, *args]


class EchoPeer:
    """``python -m tests.echo_peer`` in a subprocess (context manager; stopped by its own PID).

    Parameters
    ----------
    config : BusConfig
    role : str
        The echo's role (the other end must take the complementary one).
    mode : {"raw", "reencode"}
    """

    def __init__(self, config: BusConfig, role: str, mode: str = "raw",
                 idle_timeout: float = 30.0) -> None:
        self.command = [sys.executable, "-m", "tests.echo_peer", "--config-json",
                        config.model_dump_json(), "--role", role, "--mode", mode,
                        "--idle-timeout", str(idle_timeout)]
        self.process: subprocess.Popen | None = None

    def __enter__(self) -> EchoPeer:
        self.process = subprocess.Popen(self.command, cwd=REPO, stdout=subprocess.PIPE,
                                        stderr=subprocess.PIPE, text=True)
        return self

    def __exit__(self, *exc_info: object) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.kill()
            self.process.wait(timeout=10)

    def finish(self, transport: Transport, timeout: float = 20.0) -> dict:
        """Send the quit frame and return the peer's JSON report."""
        assert self.process is not None
        for _ in range(5):
            transport.send(ReceivedFrame(QUIT_ID, b"", 0.0))
            time.sleep(0.02)
        out, err = self.process.communicate(timeout=timeout)
        if self.process.returncode != 0:
            raise BusError(f"echo peer failed ({self.process.returncode}): {err[-2000:]}")
        return json.loads(out.strip().splitlines()[-1])


def warm_up(transport: Transport, timeout: float = 20.0) -> None:
    """Send ping frames until one comes back (the link is up both ways), then drain."""
    deadline = now() + timeout
    ping = ReceivedFrame(PING_ID, b"\x00", 0.0)
    while now() < deadline:
        transport.send(ping)
        frame = transport.recv(0.1)
        if frame is not None and frame.arbitration_id == PING_ID:
            while transport.recv(0.2) is not None:
                pass
            return
    raise BusError(f"no echo within {timeout} s on {transport.name}")


class FaultyTransport(Transport):
    """Wraps a transport and drops, duplicates or corrupts chosen outgoing frames.

    Parameters
    ----------
    inner : Transport
    drop, duplicate, corrupt : set of int
        Indices (0-based, counting every ``send``) of frames to drop, send twice, or send
        with one bit flipped in the last byte.
    drop_ids : dict of int to set of int
        Per arbitration id, indices (counting that id's sends) to drop.
    """

    name = "faulty"

    def __init__(self, inner: Transport, drop=(), duplicate=(), corrupt=(), drop_ids=None):
        super().__init__(None)
        self.inner = inner
        self.drop, self.duplicate, self.corrupt = set(drop), set(duplicate), set(corrupt)
        self.drop_ids = {k: set(v) for k, v in (drop_ids or {}).items()}
        self.sent = 0
        self._per_id: dict[int, int] = {}
        self.dropped = 0

    def _send(self, arbitration_id: int, data: bytes) -> None:
        index, self.sent = self.sent, self.sent + 1
        id_index = self._per_id.get(arbitration_id, 0)
        self._per_id[arbitration_id] = id_index + 1
        if index in self.drop or id_index in self.drop_ids.get(arbitration_id, ()):
            self.dropped += 1
            return
        if index in self.corrupt:
            data = data[:-1] + bytes([data[-1] ^ 0x01])
        frame: FrameLike = ReceivedFrame(arbitration_id, data, 0.0)
        self.inner.send(frame)
        if index in self.duplicate:
            self.inner.send(frame)

    def _recv(self, timeout):
        return self.inner.recv(timeout)

    def _close(self) -> None:
        self.inner.close()
