"""The dashboard's bus side: the newest frame values, sampled into chart rows.

Built on :class:`bus.runtime.node_base.NodeBase` (opened as the telemetry bridge opens the
bus: a Zenoh client of the plant's session, one more hub client on CAN).  Each accepted
frame updates the newest values; every ``1 / dashboard.sample_hz`` a row of
:data:`bus.dashboard.series.COLUMNS` is appended while the plant's sensor frames keep coming
(so the charts stand still once the rig stops).  A page's set point goes through
:class:`bus.setpoint_outbox.SetpointOutbox`: ``telemetry.envelope`` checked here and again by
the flight computer, which writes ``setpoints.csv``.  Records: ``dashboard_events.csv``,
``dashboard_status.json``, ``bus_dashboard.log``.
"""

from __future__ import annotations

import math
import sys
import threading
import time

from bus.catalog import NODE_STATES, NODES
from bus.dashboard.commands import CommandLimits
from bus.dashboard.records_tail import ColumnTail
from bus.dashboard.run_files import SUMMARY_FILE, TRUTH_FILE, predicted_T
from bus.dashboard.series import COMMAND_COLUMNS, Series
from bus.dashboard.server import open_server, serve
from bus.runtime.node_base import NodeBase
from bus.setpoint_outbox import SetpointOutbox
from bus.status_file import read_json

REJECTED_KEYS = ("corrupt", "wrong_length", "unknown", "foreign", "replayed", "duplicated",
                 "out_of_order")
"""Decoder counters of frames received but rejected (:data:`bus.codec.STAT_KEYS`)."""
SENSOR_SILENCE_S = 1.0
"""No sensor frame for this long: the plant is silent, rows stop."""


class DashboardNode(NodeBase):
    """The dashboard's bus side (see the module).

    Parameters
    ----------
    cfg : RigConfig
    run_dir : path
    scenario : Scenario
        The run's scenario (its sample time and command limits are the flight computer's).
    duration_s : float, optional
        Wall-clock seconds to run (``None``: until stopped).
    stop : threading.Event, optional
    """

    role = "dashboard"
    transport_role = "telemetry"

    def __init__(self, cfg, run_dir, scenario, duration_s=None, stop=None) -> None:
        self.server = open_server(cfg.dashboard, self)  # a port in use: refused before all
        super().__init__(cfg, run_dir, "dashboard", stop)
        self.settings = cfg.dashboard
        self.duration_s = duration_s
        self.scenario = scenario
        self.commands = CommandLimits.of(cfg, scenario, self.catalog)
        self.sample_time_s, self.limits = self.commands.sample_time_s, self.commands.limits
        self.series = Series(max(10, round(self.settings.keep_s * self.settings.sample_hz)))
        self.outbox = SetpointOutbox(self.catalog, cfg.telemetry.envelope,
                                     cfg.telemetry.setpoint_repeats)
        self.values: dict[str, float] = {}
        self.plant_state: int | None = None
        self.setpoints = {"accepted": 0, "refused": 0}
        self._sensors_at: float | None = None  # receive time of the newest sensor frame
        self._t0: float | None = None
        self._row_sensors: float | None = None
        self._late = ColumnTail(self.run_dir / TRUTH_FILE, "lateness_s")
        self._late_ms = math.nan
        self.url = f"http://{self.settings.host}:{self.settings.port}/"
        self.live = True
        self.envelope = cfg.telemetry.envelope

    # ------------------------------------------------------------------ bus side
    def on_frame(self, frame, timestamp: float) -> None:
        """Keep the newest value of every signal the charts show."""
        v, name = frame.values, frame.name
        if name == "sensors":
            self.values.update(V=v["airspeed_ft_s"], theta=v["pitch_rad"], H=v["altitude_ft"])
            self._sensors_at = timestamp
            if self._t0 is None:
                self._t0 = timestamp
        elif name in ("sensors_aux", "truth"):
            self.values.update(alpha=v["alpha_rad"], q=v["pitch_rate_rad_s"])
            if name == "truth":
                self.values.update(alpha_true=v["alpha_rad"], q_true=v["pitch_rate_rad_s"])
        elif name == "controls":
            self.values.update(elevator=v["elevator_rad"], flap=v["flap_rad"],
                               throttle=v["throttle"])
        elif name == "fc_state":
            self.values.update(V_ref=v["airspeed_ft_s"], theta_ref=v["pitch_rad"],
                               sensor_age_ms=v["sensor_age_ms"])
        elif name == "fc_estimate":
            self.values.update(alpha_hat=v["alpha_rad"], q_hat=v["pitch_rate_rad_s"])
        elif name == "status":
            who = "plant" if v["node"] == NODES["plant"] else "fc"
            self.values.update({f"{who}_lost": v["frames_lost"],
                                f"{who}_rejected": v["frames_corrupt"],
                                f"{who}_overruns": v["overruns"]})
        elif name == "heartbeat" and v["node"] == NODES["plant"]:
            self.plant_state = v["state"]

    def row(self, now_s: float) -> dict[str, float]:
        """The chart row of this tick (:data:`bus.dashboard.series.COLUMNS`)."""
        values = self.values
        row = {"t": now_s - self._t0, "mono": self._sensors_at, **values}
        for name in COMMAND_COLUMNS:
            row[f"{name}_sat"] = self.commands.on_limit(name, values.get(name, math.nan))
        for signal in ("alpha", "q"):
            row[f"{signal}_err"] = values.get(f"{signal}_true", math.nan) - values.get(
                f"{signal}_hat", math.nan)
        stats = self.decoder.stats.values()
        row["lost"] = sum(s["lost"] for s in stats)
        row["rejected"] = sum(s[key] for s in stats for key in REJECTED_KEYS)
        late = [value for value in self._late.take() if math.isfinite(value)]
        if late:
            self._late_ms = 1e3 * max(late)
        row["plant_late_ms"] = self._late_ms
        return row

    # ------------------------------------------------------------------ loop
    def run(self, lockstep: bool = False) -> dict:
        """Serve the page in this thread while the bus loop (:meth:`NodeBase.run`) runs in
        another; both end when the bus loop does.  Returns the node's final report."""
        result: dict = {}
        bus = threading.Thread(target=lambda: result.update(NodeBase.run(self, lockstep)),
                               name="dashboard-bus", daemon=True)
        bus.start()
        print(f"dashboard: serving {self.url}", file=sys.stderr, flush=True)
        serve(self.server, lambda: not bus.is_alive())
        bus.join()
        return result

    def main(self, transport, lockstep: bool) -> None:
        """The paced loop at ``dashboard.sample_hz`` (frame floods budgeted in real time; a
        lockstep run sends at its own pace)."""
        self.event("serving", self.url)
        if not lockstep:
            self.guard_floods(self.sample_time_s)
        self.run_paced(transport, 1.0 / self.settings.sample_hz, self.duration_s)

    def on_tick(self, transport, tick) -> None:
        """A row while the sensor frames come; a waiting set point's frame on the bus."""
        now_s = time.monotonic()
        fresh = self._sensors_at is not None and now_s - self._sensors_at < SENSOR_SILENCE_S
        if fresh and self._sensors_at != self._row_sensors:
            self.series.append(self.row(now_s))
            self._row_sensors = self._sensors_at
        self.outbox.send_due(transport, self.encoder)

    # ------------------------------------------------------------------ page side
    def request_setpoint(self, V_ref: float, theta_ref: float) -> tuple[bool, str]:  # noqa: N803
        """A page's set point: ``(True, what was sent)`` or ``(False, why it is refused)``.

        Called from the page's thread; the frame leaves on the bus thread's next tick.
        """
        values = {"airspeed_ft_s": float(V_ref), "pitch_rad": float(theta_ref)}
        if not all(map(math.isfinite, values.values())):
            reason = "set point refused: V_ref and theta_ref must be numbers"
        elif "V_ref" not in self.values:
            reason = ("set point refused: flight computer not heard yet (no fc_state frame; "
                      "a lockstep run takes none)")
        else:
            reason = self.outbox.refusal(values)
        if reason:
            self.setpoints["refused"] += 1
            self.event("refused", reason)
            return False, reason
        sent = self.outbox.put(values)
        self.setpoints["accepted"] += 1
        text = f"V_ref={sent['airspeed_ft_s']:.4g} ft/s theta_ref={sent['pitch_rad']:.5f} rad"
        self.event("setpoint", f"{text} sent")
        return True, f"sent {text} (as the setpoint frame quantizes it)"

    def page_status(self) -> dict:
        """What the page's status panel shows: the run, the sample times, the verdict so far."""
        cfg = self.cfg
        summary = read_json(self.run_dir / SUMMARY_FILE)
        fresh = self._sensors_at is not None and \
            time.monotonic() - self._sensors_at < SENSOR_SILENCE_S
        if summary:
            verdict = f"{summary.get('verdict')}: {summary.get('reason', '')}"
        elif not fresh:
            verdict = "ended (waiting for the summary)" if self._sensors_at else \
                "waiting for the plant"
        else:
            verdict = "running" + ("" if self.plant_state == NODE_STATES["running"] else
                                   " (plant not started)")
        return {
            "run_id": cfg.bus.run_id, "scenario": self.scenario.name,
            "transport": cfg.bus.transport, "mode": "live", "sample_time_s": self.sample_time_s,
            "critical_T_s": predicted_T(self.run_dir, bool(summary)),
            "verdict": verdict, "setpoints": dict(self.setpoints),
            "frames": {name: {"received": s["received"], "lost": s["lost"],
                              "rejected": sum(s[key] for key in REJECTED_KEYS)}
                       for name, s in self.decoder.stats.items() if s["received"]},
        }

    def status(self) -> dict:
        """The dashboard's figures: where it serves, rows, set points."""
        return {"url": self.url, "rows": self.series.count, "setpoints": dict(self.setpoints)}

    def close(self) -> None:
        """Close the lateness tail, then the records."""
        self._late.close()
        super().close()
