"""Which run holds which port on this host: run ids, port claims, free ports.

Two rigs on one host must never share a bus by accident.  ``rig up`` gives every run a run id
(:func:`new_run_id`) and, before it starts anything, claims the ports its bus listens on (the
plant's Zenoh endpoints, the CAN hub's port) with :func:`claim_ports`: one small JSON file
per port in a per-user folder of the temporary directory (:data:`REGISTRY`), created
atomically, naming the run id, its process and run directory.  A second run on a claimed
port is refused with :class:`PortInUse` naming the port and the run holding it, before any
process starts; a claim whose process is gone (a run killed with SIGKILL) is stale and is
taken over, and the run says so (:attr:`PortClaim.taken_over`).  A port taken by a program
that is not a hilrig run makes the hub or the plant fail to start, and the run's verdict
names that cause.  With ``bus.free_ports``
(``rig up --free-ports``) the run listens on free ports instead (:func:`free_port_overrides`),
so both rigs run isolated.
"""

from __future__ import annotations

import json
import os
import secrets
import socket
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from bus.catalog import RUN_TAG_BITS, run_tag
from bus.errors import BusError
from config.bus_schema import BusConfig

REGISTRY = Path(tempfile.gettempdir()) / f"hilrig-ports-{os.getuid()}"
"""Folder of the port claims of this user's runs."""


class PortInUse(BusError):
    """A port the run needs is held by another run or another program."""


@dataclass(frozen=True)
class BusPort:
    """One TCP port a run listens on.

    Attributes
    ----------
    setting : str
        The config key it comes from (``bus.zenoh.listen``, ``bus.can.hub_port``).
    host : str
    port : int
    """

    setting: str
    host: str
    port: int


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free on ``host`` a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]


def tcp_endpoint(endpoint: str) -> tuple[str, int] | None:
    """``(host, port)`` of a Zenoh ``tcp/<host>:<port>`` endpoint, ``None`` for other forms."""
    protocol, _, address = endpoint.partition("/")
    host, colon, port = address.rpartition(":")
    if protocol != "tcp" or not colon or not port.isdigit():
        return None
    return host.strip("[]"), int(port)


def bus_ports(bus: BusConfig) -> list[BusPort]:
    """The TCP ports a run of ``bus`` listens on (Zenoh: the plant's; CAN: a hub it starts)."""
    if bus.transport == "zenoh":
        found = (tcp_endpoint(e) for e in bus.zenoh.listen)
        return [BusPort("bus.zenoh.listen", *hp) for hp in found if hp is not None]
    can = bus.can
    if can.interface == "remote" and can.start_hub:
        return [BusPort("bus.can.hub_port", can.hub_host, can.hub_port)]
    return []


def free_port_overrides(bus: BusConfig) -> list[str]:
    """``--set`` overrides that move every listening port of ``bus`` to a free one."""
    if bus.transport == "zenoh":
        endpoints = []
        for endpoint in bus.zenoh.listen:
            hp = tcp_endpoint(endpoint)
            endpoints.append(endpoint if hp is None else f"tcp/{hp[0]}:{free_port(hp[0])}")
        listen = json.dumps(endpoints)
        return [f"bus.zenoh.listen={listen}", f"bus.zenoh.connect={listen}"]
    if bus.can.interface == "remote" and bus.can.start_hub:
        return [f"bus.can.hub_port={free_port(bus.can.hub_host)}"]
    return []


def process_start(pid: int) -> int | None:
    """When process ``pid`` started (clock ticks after boot, ``/proc``), ``None`` if unknown."""
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19])
    except (OSError, IndexError, ValueError):
        return None


def holder_alive(claim: dict) -> bool:
    """Whether the process of a claim still runs (the same process: a pid reused by another
    program since is not the claim's holder)."""
    try:
        pid = int(claim.get("pid") or 0)
    except (TypeError, ValueError):
        return False
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    started = claim.get("pid_start")
    return started is None or process_start(pid) in (None, started)


def active_runs() -> list[dict]:
    """The claims of runs whose process is still alive (one entry per claimed port)."""
    runs = []
    for path in sorted(REGISTRY.glob("*.json")) if REGISTRY.is_dir() else []:
        try:
            claim = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(claim, dict) and holder_alive(claim):
            runs.append(claim)
    return runs


def new_run_id(taken_tags: set[int] | None = None) -> str:
    """A fresh run id ``<UTC time>-<6 hex>`` whose run tag is the smallest one that no active
    run on this host holds (and not the tag of the default id ``run0``, which nodes started
    by hand use).

    The tag is chosen rather than random so that, with no other run active, every run gets
    the same one and a rerun of the same config records the same bytes (lockstep
    recordings are bit for bit reproducible); the run id itself stays unique.
    """
    if taken_tags is None:
        taken_tags = {run_tag(c["run_id"]) for c in active_runs() if "run_id" in c}
    free = sorted(set(range(1 << RUN_TAG_BITS)) - set(taken_tags) - {run_tag("run0")})
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    while True:  # about 16 draws on average
        run_id = f"{stamp}-{secrets.token_hex(3)}"
        if not free or run_tag(run_id) == free[0]:
            return run_id


@dataclass
class PortClaim:
    """The ports one run holds (:func:`claim_ports`); :meth:`release` gives them back."""

    run_id: str
    ports: list[BusPort]
    paths: list[Path] = field(default_factory=list)
    taken_over: list[str] = field(default_factory=list)
    """One line per stale claim (its process gone) this claim replaced."""

    def update(self, **info: object) -> None:
        """Add ``info`` (e.g. the run directory) to every claim file."""
        for path in self.paths:
            claim = json.loads(path.read_text())
            claim.update(info)
            _write(path, claim)

    def release(self) -> None:
        """Remove this run's claim files (idempotent)."""
        for path in self.paths:
            try:
                if json.loads(path.read_text()).get("run_id") == self.run_id:
                    path.unlink()
            except (OSError, ValueError):
                pass
        self.paths = []

    def __enter__(self) -> PortClaim:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.release()


def _write(path: Path, claim: dict) -> None:
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text(json.dumps(claim))
    os.replace(tmp, path)


def _describe(port: BusPort, holder: dict) -> str:
    where = f", run directory {holder['run_dir']}" if holder.get("run_dir") else ""
    return (f"{port.setting}: port {port.host}:{port.port} is in use by hilrig run "
            f"{holder.get('run_id')} (pid {holder.get('pid')}{where})")


def claim_ports(bus: BusConfig, run_id: str, **info: object) -> PortClaim:
    """Claim every port a run of ``bus`` listens on for ``run_id``.

    Raises
    ------
    PortInUse
        A port is claimed by a live run (the message names the port and that run's id, pid
        and run directory).
    """
    claim = PortClaim(run_id, bus_ports(bus))
    REGISTRY.mkdir(mode=0o700, exist_ok=True)
    hint = ("; let this run pick free ports (rig up --free-ports, or --set "
            "bus.free_ports=true) or choose other ones")
    try:
        for port in claim.ports:
            path = REGISTRY / f"{port.host}_{port.port}.json"
            record = {"run_id": run_id, "pid": os.getpid(),
                      "pid_start": process_start(os.getpid()), "setting": port.setting,
                      "host": port.host, "port": port.port, **info}
            for _ in range(3):
                try:
                    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
                except FileExistsError:
                    try:
                        holder = json.loads(path.read_text())
                    except (OSError, ValueError):
                        holder = {}
                    if holder_alive(holder):
                        raise PortInUse(_describe(port, holder) + hint) from None
                    path.unlink(missing_ok=True)  # a dead run's claim
                    claim.taken_over.append(
                        f"{port.setting}: port {port.host}:{port.port}: the claim of hilrig run "
                        f"{holder.get('run_id')} (pid {holder.get('pid')}) is stale, its "
                        "process is gone; taken over")
                    continue
                with os.fdopen(fd, "w") as handle:
                    json.dump(record, handle)
                claim.paths.append(path)
                break
            else:
                raise PortInUse(f"{port.setting}: cannot claim port {port.host}:{port.port} "
                                f"({path} keeps reappearing)")
    except BaseException:
        claim.release()
        raise
    return claim
