"""The telemetry bridge node: bus frames out as MAVLink 2 streams, commands and parameters in.

Built on :class:`bus.runtime.node_base.NodeBase`: every ``1 / telemetry.tick_hz`` it takes the
bus frames (sensors, controls, truth, fc_state, fc_estimate, status, heartbeat), the ground
station's messages, and sends each stream that is due.  A set point (``MAV_CMD_DO_CHANGE_SPEED``
or a ``V_REF`` / ``THETA_REF`` PARAM_SET) is checked against ``telemetry.envelope`` and goes
to the flight computer as the ``setpoint`` frame (only the newest accepted one waits to be
sent); a refusal is answered (COMMAND_ACK ``MAV_RESULT_DENIED``, or PARAM_VALUE with the value
in force) and explained by a STATUSTEXT.  A PARAM_SET whose ``param_type`` is not REAL32 is
refused.  Commands and PARAM_SETs beyond their sender's budget
(:class:`bus.telemetry.intake.SenderBudget`) are counted as ``rate_limited`` and answered
(COMMAND_ACK ``MAV_RESULT_TEMPORARILY_REJECTED``, or PARAM_VALUE with the value in force);
the ground station's datagrams are read at a bounded number per tick, garbage counted
(:class:`bus.telemetry.intake.Intake`, ``gcs_input`` in the status).
Records: ``telemetry_events.csv`` (commands, refusals, rejected messages, alerts),
``telemetry_status.json``, ``bus_telemetry.log``.
"""

from __future__ import annotations

import sys
import time

from bus.catalog import NODE_STATES, NODES
from bus.runtime.node_base import NodeBase
from bus.setpoint_outbox import SetpointOutbox
from bus.telemetry import messages as msg
from bus.telemetry.intake import Intake, SenderBudget
from bus.telemetry.link import SigningGuard, load_key, mavlink, open_link
from config.errors import ConfigError

STREAMS = {
    "heartbeat": lambda n: n.send_heartbeat(), "sys_status": lambda n: n.send_sys_status(),
    "system_time": lambda n: n.link.mav.system_time_send(int(time.time() * 1e6),
                                                         n.aircraft.boot_ms()),
    "attitude": lambda n: msg.send_attitude(n.link.mav, n.aircraft),
    "vfr_hud": lambda n: msg.send_vfr_hud(n.link.mav, n.aircraft),
    "global_position_int": lambda n: msg.send_global_position(n.link.mav, n.aircraft),
    "hil_state_quaternion": lambda n: msg.send_hil_state(n.link.mav, n.aircraft),
    "named_value_float": lambda n: msg.send_named_values(n.link.mav, n.aircraft),
}
"""Stream name (a ``telemetry.rates`` key) -> sender."""
RATE_PARAMS = {"SR_HEARTBEAT": "heartbeat", "SR_SYS_STATUS": "sys_status",
               "SR_SYSTEM_TIME": "system_time", "SR_ATTITUDE": "attitude",
               "SR_VFR_HUD": "vfr_hud", "SR_GLOBAL_POS": "global_position_int",
               "SR_HIL_STATE": "hil_state_quaternion", "SR_NAMED_VALUE": "named_value_float"}
"""Stream-rate parameters [Hz]: the bridge's own, safe to change while running."""
SETPOINT_PARAMS = {"V_REF": ("airspeed_ft_s", msg.FT), "THETA_REF": ("pitch_rad", 1.0)}
"""Set-point parameters: signal of the ``setpoint`` frame, SI units per model unit."""
FRAME_VALUES = {"fc_state": {"airspeed_ft_s": "V_ref_ft_s", "pitch_rad": "theta_ref_rad"},
                "fc_estimate": {"alpha_rad": "alpha_hat_rad", "pitch_rate_rad_s": "q_hat_rad_s"}}
"""Frames whose signal names mean something else there (bus name -> ``Aircraft`` name)."""
REFUSED_OUT_OF_ENVELOPE = 1
"""COMMAND_ACK ``result_param2`` of a set point outside ``telemetry.envelope``."""
REFUSED_NO_FLIGHT_COMPUTER = 2
"""COMMAND_ACK ``result_param2`` before the flight computer's set point was heard."""


class TelemetryNode(NodeBase):
    """The bridge (see the module); ``run()`` runs it until stopped or ``duration_s``."""

    role = "telemetry"

    def __init__(self, cfg, run_dir, duration_s=None, stop=None) -> None:
        super().__init__(cfg, run_dir, "telemetry", stop)
        self.settings = cfg.telemetry
        self.duration_s = duration_s
        self.rates = dict(self.settings.rates.model_dump())
        for name, signal in (("airspeed_ft_s", "airspeed_ft_s"), ("pitch_rad", "pitch_rad")):
            low, high = getattr(self.settings.envelope, name)
            spec = self.catalog.signal("setpoint", signal)
            if low < spec.minimum or high > spec.maximum:
                raise ConfigError(f"telemetry.envelope.{name} = [{low}, {high}] exceeds the "
                                  f"setpoint frame's range [{spec.minimum}, {spec.maximum}]")
        self.aircraft = msg.Aircraft(self.settings.home)
        self.link = open_link(self.settings.gcs, self.settings.system_id,
                              self.settings.component_id)
        key, self.key_source = load_key(self.settings.signing)
        self.guard = SigningGuard(self.link.mav, key, self.settings.signing.link_id) \
            if key else None
        self.commands = {"accepted": 0, "refused": 0, "unsupported": 0, "rate_limited": 0}
        self.intake = Intake(self.link, self.guard, self.settings.receive_buffer_bytes)
        self.budget = SenderBudget()
        self.alerts: dict[str, bool] = {}
        self._next = dict.fromkeys(STREAMS, 0.0)
        self.outbox = SetpointOutbox(self.catalog, self.settings.envelope,
                                     self.settings.setpoint_repeats)
        self._heard: dict[str, float] = {}
        self._running_since: float | None = None
        self._load = 0.0

    # ------------------------------------------------------------------ bus side
    def on_frame(self, frame, timestamp: float) -> None:
        """Keep the newest values; the nodes' health frames feed the alerts."""
        self._heard[frame.name] = timestamp
        values = frame.values
        if frame.name == "clock":  # the nodes' clock exchange: nothing for a ground station
            return
        if frame.name == "status":
            who = "plant" if values["node"] == NODES["plant"] else "fc"
            self.aircraft.values[f"overruns_{who}"] = values["overruns"]
            self.aircraft.values[f"corrupt_{who}"] = values["frames_corrupt"]
            if who == "fc":
                self.alert("saturation", bool(values["saturated"]), "controls saturated")
            return
        if frame.name == "heartbeat":
            self.aircraft.values[f"state_{values['node']}"] = values["state"]
            return
        if frame.name == "sensors" and frame.saturated:
            self.alert("divergence", True, f"divergence: {', '.join(sorted(frame.saturated))} "
                                           f"at the A/D's full scale")
        names = FRAME_VALUES.get(frame.name, {})
        for signal, value in values.items():
            self.aircraft.values[names.get(signal, signal)] = value

    def alert(self, kind: str, active: bool, text: str) -> None:
        """STATUSTEXT and an event when an alert starts (once per episode)."""
        if active and not self.alerts.get(kind):
            self.statustext(text, mavlink.MAV_SEVERITY_WARNING)
            self.event(kind, text)
        self.alerts[kind] = active

    def _watch(self, now: float) -> None:
        cfg = self.cfg
        if "controls" in self._heard:
            age = now - self._heard["controls"]
            limit = cfg.rig.watchdog.periods * cfg.controller.law.sample_time_s
            self.alert("watchdog", age > limit and now - self._heard.get("sensors", 0) < limit,
                       f"watchdog: no controls for {age:.2f} s (> {limit:.2f} s)")
        if "sensors" in self._heard:
            silent = now - self._heard["sensors"]
            self.alert("silence", silent > 1.0, f"plant silent for {silent:.1f} s")
        running = self.aircraft.get(f"state_{NODES['plant']}", -1) == NODE_STATES["running"]
        if running and self._running_since is None:
            self._running_since = now
        if self._running_since is not None and now > self._running_since + 1.0:
            fraction = self.aircraft.get("overruns_plant") * cfg.simulation.plant_step_s / (
                now - self._running_since)
            limit = cfg.rig.budgets.overrun_fraction
            self.alert("timing", fraction > limit, f"timing budget: plant overruns "
                                                   f"{fraction:.2%} > {limit:.2%}")
        foreign = sum(s["corrupt"] + s["unknown"] + s["wrong_length"]
                      for s in self.decoder.stats.values()) + self.aircraft.get(
            "corrupt_plant") + self.aircraft.get("corrupt_fc")
        self.alert("foreign", foreign > self.alerts.get("foreign_seen", 0),
                   f"foreign or corrupt frames on the bus: {int(foreign)}")
        self.alerts["foreign_seen"] = foreign

    # ------------------------------------------------------------------ loop
    def main(self, transport, lockstep: bool) -> None:
        """Announce the link's security, then run the paced loop."""
        if self.guard is None:
            text = "commands unauthenticated: no signing key"
            print(f"telemetry: {text}: {self.key_source}", file=sys.stderr)
        else:
            text = f"MAVLink 2 signing on (key from {self.key_source})"
        self.event("signing", text)
        self.statustext(text, mavlink.MAV_SEVERITY_NOTICE)
        self.period_s = 1.0 / self.settings.tick_hz
        self.guard_floods(self.cfg.controller.law.sample_time_s)
        self.run_paced(transport, self.period_s, self.duration_s)

    def on_tick(self, transport, tick) -> None:
        """Ground-station messages in, due streams out, pending set-point frames on the bus."""
        now_s = started = time.monotonic()
        for message in self.intake.take():
            self.handle(message, now_s)
        if self.guard and self.guard.last_rejected:
            self.event("rejected", self.guard.last_rejected)
            self.guard.last_rejected = None
        self.aircraft.advance(now_s)
        self._watch(now_s)
        for name, send in STREAMS.items():
            rate = self.rates[name]
            if rate > 0 and now_s >= self._next[name]:
                due = self._next[name] + 1.0 / rate
                self._next[name] = due if due > now_s else now_s + 1.0 / rate
                send(self)
        self.outbox.send_due(transport, self.encoder)
        busy = (time.monotonic() - started) * self.settings.tick_hz
        self._load += 0.1 * (busy - self._load)

    # ------------------------------------------------------------------ ground station side
    def handle(self, message, now_s: float = 0.0) -> None:
        """Dispatch one MAVLink message from the ground station (commands and PARAM_SET
        beyond their sender's budget are counted and answered, not applied)."""
        kind = message.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT", "PARAM_SET") and not self.budget.allow(
                (message.get_srcSystem(), message.get_srcComponent()), now_s):
            self.commands["rate_limited"] += 1
            if kind != "PARAM_SET":
                self.ack(message.command, mavlink.MAV_RESULT_TEMPORARILY_REJECTED)
            elif message.param_id in self.param_names():
                self.send_param(message.param_id)  # the value in force
            return
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self.command(message)
        elif kind == "PARAM_REQUEST_LIST":
            for index, name in enumerate(self.param_names()):
                self.send_param(name, index)
        elif kind == "PARAM_REQUEST_READ":
            names = self.param_names()
            name = message.param_id if message.param_index < 0 else (
                names[message.param_index] if message.param_index < len(names) else "")
            if name in names:
                self.send_param(name)
        elif kind == "PARAM_SET":
            self.param_set(message.param_id, message.param_value, message.param_type)

    def command(self, message) -> None:
        """COMMAND_LONG / COMMAND_INT: DO_CHANGE_SPEED sets V_ref; anything else UNSUPPORTED."""
        if message.command != mavlink.MAV_CMD_DO_CHANGE_SPEED:
            self.commands["unsupported"] += 1
            self.ack(message.command, mavlink.MAV_RESULT_UNSUPPORTED)
            return
        if message.param2 < 0:  # -1: no change
            self.ack(message.command, mavlink.MAV_RESULT_ACCEPTED)
            return
        refusal = self.request_setpoint("airspeed_ft_s", message.param2 / msg.FT)
        self.ack(message.command, mavlink.MAV_RESULT_DENIED if refusal else
                 mavlink.MAV_RESULT_ACCEPTED, refusal or 0)

    def request_setpoint(self, signal: str, value: float) -> int | None:
        """Queue a set-point frame if ``value`` (model units) is inside the envelope.

        Returns ``None`` when accepted, else the refusal code (STATUSTEXT says why).
        """
        current = dict(self.outbox.commanded) or {
            "airspeed_ft_s": self.aircraft.values.get("V_ref_ft_s"),
            "pitch_rad": self.aircraft.values.get("theta_ref_rad")}
        refusal = self.settings.envelope.refusal(signal, value)
        if None in current.values():
            text, code = "set point refused: flight computer not heard yet", \
                REFUSED_NO_FLIGHT_COMPUTER
        elif refusal:
            name, si = next((n, k) for n, (sig, k) in SETPOINT_PARAMS.items() if sig == signal)
            low, high = (si * v for v in getattr(self.settings.envelope, signal))
            self.event("refused", refusal)
            text, code = (f"{name} {value * si:.4g} refused: not in [{low:.4g}, {high:.4g}]",
                          REFUSED_OUT_OF_ENVELOPE)
        else:
            current[signal] = value
            self.outbox.put(current)  # coalesced: only the newest set point waits to be sent
            self.commands["accepted"] += 1
            self.event("setpoint", f"{signal} = {value:.6g} sent")
            return None
        self.commands["refused"] += 1
        self.statustext(text, mavlink.MAV_SEVERITY_WARNING)
        self.event("refused", text)
        return code

    def param_names(self) -> list[str]:
        """Every parameter: the set points, then the stream rates."""
        return [*SETPOINT_PARAMS, *RATE_PARAMS]

    def param_value(self, name: str) -> float:
        """A parameter in SI units (set points: the last one sent, else the flight
        computer's in force)."""
        if name in RATE_PARAMS:
            return float(self.rates[RATE_PARAMS[name]])
        signal, si = SETPOINT_PARAMS[name]
        bus_name = FRAME_VALUES["fc_state"][signal]
        return float(self.outbox.commanded.get(
            signal, self.aircraft.values.get(bus_name, float("nan"))) * si)

    def send_param(self, name: str, index: int | None = None) -> None:
        """PARAM_VALUE of one parameter."""
        names = self.param_names()
        self.link.mav.param_value_send(name.encode(), self.param_value(name),
                                       mavlink.MAV_PARAM_TYPE_REAL32, len(names),
                                       names.index(name) if index is None else index)

    def param_set(self, name: str, value: float,
                  param_type: int = mavlink.MAV_PARAM_TYPE_REAL32) -> None:
        """Apply a PARAM_SET and answer with the value in force (every parameter is a
        REAL32: another ``param_type`` is refused)."""
        if name in self.param_names() and param_type != mavlink.MAV_PARAM_TYPE_REAL32:
            self.commands["refused"] += 1
            text = f"{name} refused: param_type {param_type}, not REAL32"
            self.statustext(text, mavlink.MAV_SEVERITY_WARNING)
            self.event("refused", text)
        elif name in RATE_PARAMS:
            if 0 <= value <= self.settings.tick_hz:
                self.rates[RATE_PARAMS[name]] = float(value)
                self.event("param", f"{name} = {value:g} Hz")
            else:
                self.statustext(f"{name} refused: {value:g} outside [0, "
                                f"{self.settings.tick_hz:g}] Hz", mavlink.MAV_SEVERITY_WARNING)
        elif name in SETPOINT_PARAMS:
            signal, si = SETPOINT_PARAMS[name]
            self.request_setpoint(signal, value / si)
        else:
            self.statustext(f"unknown parameter {name}", mavlink.MAV_SEVERITY_WARNING)
            return
        self.send_param(name)

    def ack(self, command: int, result: int, reason: int = 0) -> None:
        """COMMAND_ACK (``result_param2``: the refusal code)."""
        self.link.mav.command_ack_send(command, result, 0, reason, 0, 0)

    def statustext(self, text: str, severity: int) -> None:
        """STATUSTEXT (at most 50 characters, as the message allows)."""
        self.link.mav.statustext_send(severity, text[:50].encode())

    def send_heartbeat(self) -> None:
        """HEARTBEAT: fixed wing, active while the plant runs."""
        running = self.aircraft.get(f"state_{NODES['plant']}", -1) == NODE_STATES["running"]
        self.link.mav.heartbeat_send(
            mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_GENERIC,
            mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED, 0,
            mavlink.MAV_STATE_ACTIVE if running else mavlink.MAV_STATE_STANDBY)

    def send_sys_status(self) -> None:
        """SYS_STATUS: airspeed/altitude sensors healthy while fresh; bus loss as drop rate."""
        sensors = (mavlink.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
                   | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE)
        fresh = time.monotonic() - self._heard.get("sensors", -1e9) < 1.0
        stats = self.decoder.stats.values()
        received = sum(s["received"] for s in stats) or 1
        lost = sum(s["lost"] for s in stats)
        load = round(1000 * min(1.0, self._load))  # share of the tick period spent working
        self.link.mav.sys_status_send(sensors, sensors, sensors if fresh else 0, load,
                                      0xFFFF, -1, -1, min(10000, round(1e4 * lost / received)),
                                      min(65535, lost), 0, 0, 0, 0)

    def status(self) -> dict:
        """The bridge's figures: commands, signing, alerts, stream rates."""
        return {"gcs": self.settings.gcs, "commands": dict(self.commands),
                "gcs_input": self.intake.report(),
                "signing": {"enabled": self.guard is not None, "key_source": self.key_source,
                            **(self.guard.counts if self.guard else {}),
                            "rejected": self.guard.rejected() if self.guard else 0},
                "rates_hz": dict(self.rates),
                "alerts": sorted(k for k, v in self.alerts.items() if v is True)}

    def close(self) -> None:
        """Close the MAVLink link (its last kernel drop count kept), then the records."""
        self.intake.report()
        self.link.close()
        super().close()
