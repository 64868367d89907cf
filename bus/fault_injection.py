"""Faults injected in a node's own sending transport (``rig soak --fault-site sender``).

On ``socketcan`` (one kernel bus) there is no second side for the fault proxy
(:mod:`bus.fault_proxy`) to relay to, so the faults go into each node's sends instead:
``rig soak`` puts a :class:`~bus.faults.FaultPlan` in the nodes' environment
(:data:`FAULT_ENV`), and a node wraps the transport it opens
(:meth:`bus.runtime.node_base.NodeBase.open`) with :func:`injection_from_env`.  The transport
factory (:func:`bus.backends.open_transport`) knows nothing of faults, so the proxy, which
opens its sides with it, never injects twice.  The plan travels in the environment because
the nodes are processes that the rig runner starts (``UpOptions.node_env``) with the command
line of a plain ``rig up``; only a node reads it, where it opens its transport.
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

from bus.faults import FaultLog, FaultModel, FaultPlan, FaultScheduler, stream_name
from bus.status_file import write_json_atomic
from bus.transport import ReceivedFrame, Transport

FAULT_ENV = "HILRIG_FAULTS"
"""Environment variable holding a fault plan (JSON) for the sending transport of a node
(:func:`injection_from_env`)."""


def injection_from_env(transport: Transport, role: str) -> Transport:
    """Wrap ``transport`` in a :class:`FaultInjectingTransport` if :data:`FAULT_ENV` asks.

    The variable holds a :class:`FaultPlan` as JSON (set by ``rig soak --fault-site sender``
    in the nodes' environment).  Without it the transport is returned unchanged.
    """
    text = os.environ.get(FAULT_ENV)
    if not text:
        return transport
    return FaultInjectingTransport(transport, FaultPlan.from_json(text), role)


class FaultInjectingTransport(Transport):
    """Faults in the sending transport: frames pass a :class:`FaultModel` before the wire.

    The recorder of the outer transport records what the node sent (before the faults);
    what was injected is in ``faults_<role>-<pid>.csv`` / ``.json`` of the plan's directory
    (rewritten every 0.5 s and at the close).

    Parameters
    ----------
    inner : Transport
        The real transport (without a recorder).
    plan : FaultPlan
    role : str
        The sending node.
    """

    name = "faulty"

    def __init__(self, inner, plan: FaultPlan, role: str) -> None:
        super().__init__(inner.recorder)
        inner.recorder = None
        self.inner = inner
        self.name = f"{inner.name}+faults"
        self.stream = stream_name(role)
        directory = Path(plan.directory)
        directory.mkdir(parents=True, exist_ok=True)
        name = f"faults_{role}-{os.getpid()}"  # a restarted node writes its own files
        self._json = directory / f"{name}.json"
        self.log = FaultLog(directory / f"{name}.csv")
        self.model = FaultModel(plan.spec, plan.seed, self.stream)
        self.plan = plan
        self._lock = threading.Lock()
        self.scheduler = FaultScheduler(self._wire, self.log)
        self._next_dump = 0.0

    def _wire(self, _stream: str, arbitration_id: int, data: bytes) -> None:
        with self._lock:
            self.inner.send(ReceivedFrame(arbitration_id, data, 0.0))

    def _send(self, arbitration_id: int, data: bytes) -> None:
        self.scheduler.submit(self.stream, arbitration_id,
                              self.model.decide(arbitration_id, data))
        now = time.monotonic()
        if now >= self._next_dump:
            self._next_dump = now + 0.5
            self._dump()

    def _dump(self, final: bool = False) -> None:
        self.log.flush()
        write_json_atomic(self._json, {"site": "sender", "stream": self.stream,
                                       "spec": self.plan.spec.as_dict(), "seed": self.plan.seed,
                                       "final": final, "counts": self.log.snapshot()})

    def _recv(self, timeout):
        return self.inner.recv(timeout)

    def _connected(self) -> bool:
        return self.inner._connected()

    def _close(self) -> None:
        try:
            self.scheduler.close()
            self._dump(final=True)
            self.log.close()
        finally:
            self.inner.close()
