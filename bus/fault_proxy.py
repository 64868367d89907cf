"""The fault proxy: a separate process relaying every frame between plant and flight computer.

The two nodes are not linked to each other; each is linked to one side of the proxy:

* **Zenoh**: the plant listens as usual; the proxy's plant side connects to it, its flight
  computer side listens on its own endpoint, where the flight computer connects (peer mode
  does not forward between links, so the proxy is the only path).  Both sides use the run's
  key expressions, so the frames are relayed unchanged.
* **CAN hub** (python-can-remote): two hubs, the plant on one and the flight computer on the
  other; the proxy is a client of both.

Every frame taken on one side passes a :class:`bus.faults.FaultModel` of its direction and
is delivered on the other side by a :class:`bus.faults.FaultScheduler`.  Records (in
``--run-dir``): ``proxy_from_plant.log`` and ``proxy_from_fc.log`` (candump: every frame as
the proxy took it, before the faults -- the index of a frame of one type is its line number
among that type's lines), ``faults_proxy.csv`` (each fault injected, with the frame's index)
and ``faults_proxy.json`` (counts, rewritten every 0.5 s, ``"final": true`` at the end).

``python -m bus.fault_proxy --plant-side JSON --fc-side JSON --plan JSON --run-dir DIR``
(both sides as :class:`config.bus_schema.BusConfig` JSON); SIGTERM ends it.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path

from bus.backends import open_transport
from bus.faults import FaultLog, FaultModel, FaultPlan, FaultScheduler, stream_name
from bus.recording import BusRecorder
from bus.runtime.signals import stop_on_signals
from bus.status_file import write_json_atomic
from bus.transport import ReceivedFrame, Transport
from config.bus_schema import BusConfig
from config.errors import HilrigError

SIDES = {"plant": "proxy_from_plant.log", "flight_computer": "proxy_from_fc.log"}
"""The log of the frames the proxy took from each node."""
STATUS_FILE = "faults_proxy.json"
POLL_S = 0.05


class FaultProxy:
    """Relay with faults between a plant-side and a flight-computer-side transport.

    Parameters
    ----------
    plant_side, fc_side : BusConfig
        How to reach each node (the plant side is opened as a ``flight_computer`` would
        open it, the flight-computer side as the ``plant`` would: it listens).
    plan : FaultPlan
    run_dir : path
    """

    def __init__(self, plant_side: BusConfig, fc_side: BusConfig, plan: FaultPlan,
                 run_dir: str | Path) -> None:
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.plan = plan
        self.log = FaultLog(self.run_dir / "faults_proxy.csv")
        self.recorders = {role: BusRecorder(self.run_dir / name) for role, name in SIDES.items()}
        self.transports: dict[str, Transport] = {}
        self.transports["plant"] = open_transport(plant_side, "flight_computer")
        self.transports["flight_computer"] = open_transport(fc_side, "plant")
        self.models = {role: FaultModel(plan.spec, plan.seed, stream_name(role)) for role in SIDES}
        self._send_locks = {role: threading.Lock() for role in SIDES}
        self.scheduler = FaultScheduler(self._deliver, self.log)
        self.errors: list[str] = []

    def _deliver(self, stream: str, arbitration_id: int, data: bytes) -> None:
        target = "flight_computer" if stream.startswith("plant->") else "plant"
        with self._send_locks[target]:
            self.transports[target].send(ReceivedFrame(arbitration_id, data, 0.0))

    def _relay(self, source: str, stop: threading.Event) -> None:
        transport, recorder = self.transports[source], self.recorders[source]
        model, stream = self.models[source], stream_name(source)
        while not stop.is_set():
            try:
                frame = transport.recv(POLL_S)
            except Exception as exc:  # noqa: BLE001 - a dead hub raises its library's errors
                self._error(f"{source} side: {exc!r}" if not isinstance(exc, HilrigError)
                            else f"{source} side: {exc}")
                time.sleep(POLL_S)
                continue
            if frame is None:
                continue
            recorder.write(frame.arbitration_id, frame.data, frame.timestamp, is_rx=True)
            self.scheduler.submit(stream, frame.arbitration_id,
                                  model.decide(frame.arbitration_id, frame.data))

    def _error(self, text: str) -> None:
        """Keep an error (once while it repeats: a dead link fails every poll)."""
        if not self.errors or self.errors[-1] != text:
            self.errors.append(text)

    def status(self, final: bool = False) -> dict:
        """Counts per direction and frame id, the spec, the seed and any errors."""
        return {"site": "proxy", "final": final, "spec": self.plan.spec.as_dict(),
                "seed": self.plan.seed, "counts": self.log.snapshot(),
                "errors": (self.errors + self.scheduler.errors)[-20:]}

    def run(self, stop: threading.Event) -> dict:
        """Relay until ``stop`` is set; return the final status."""
        threads = [threading.Thread(target=self._relay, args=(role, stop), daemon=True,
                                    name=f"relay-{role}") for role in SIDES]
        for thread in threads:
            thread.start()
        try:
            while not stop.wait(0.5):
                self.log.flush()
                write_json_atomic(self.run_dir / STATUS_FILE, self.status())
        finally:
            stop.set()
            for thread in threads:
                thread.join(timeout=2.0)
            self.scheduler.close()
            for role, transport in self.transports.items():
                try:  # a side whose hub died may fail to close: its recording still must
                    transport.close()
                except Exception as exc:  # noqa: BLE001 - the library's own errors
                    self._error(f"{role} side: closing: {exc!r}")
            for recorder in self.recorders.values():
                recorder.close()
            self.log.close()
            final = self.status(final=True)
            write_json_atomic(self.run_dir / STATUS_FILE, final)
        return final


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, relay until SIGTERM/SIGINT."""
    parser = argparse.ArgumentParser(prog="python -m bus.fault_proxy", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--plant-side", required=True, help="BusConfig JSON of the plant side")
    parser.add_argument("--fc-side", required=True, help="BusConfig JSON of the FC side")
    parser.add_argument("--plan", required=True, help="FaultPlan JSON")
    parser.add_argument("--run-dir", required=True)
    args = parser.parse_args(argv)
    stop = stop_on_signals()
    try:
        proxy = FaultProxy(BusConfig.model_validate_json(args.plant_side),
                           BusConfig.model_validate_json(args.fc_side),
                           FaultPlan.from_json(args.plan), args.run_dir)
    except HilrigError as exc:
        print(f"fault proxy: error: {exc}", file=sys.stderr)
        return 2
    proxy.run(stop)
    return 0


if __name__ == "__main__":
    sys.exit(main())
