"""A scripted pymavlink ground station, run by the tests as a separate process.

``python tests/mavlink_gcs.py ADDRESS PLAN_JSON [--key HEX [--accept-any]]`` listens on
``ADDRESS`` (e.g. ``udpin:127.0.0.1:14550``), runs the plan's steps in order and prints one
JSON document:
per step its result, plus every STATUSTEXT and every VFR_HUD airspeed with its time, and
``sent``: the datagrams it sent.

Steps: ``{"wait": TYPE, "timeout": S}``, ``{"active": S}`` (a HEARTBEAT with
MAV_STATE_ACTIVE: the rig runs), ``{"count": S}`` (messages per type in a window),
``{"speed": M_S, "timeout": S}`` (COMMAND_LONG MAV_CMD_DO_CHANGE_SPEED, waits for
COMMAND_ACK; with ``"retry_s": R`` sent again, confirmation incremented, every R seconds
without one, as MAVLink's command protocol has it), ``{"replay": M_S, "timeout": S}`` (one
signed DO_CHANGE_SPEED sent twice, byte for byte: up to S (20) s for the first one's
COMMAND_ACK, 3 s for the replay's),
``{"param_set": [NAME, VALUE]}`` (waits for its PARAM_VALUE; ``[NAME, VALUE, TYPE]`` with
that ``param_type``), ``{"param_list": true}``, ``{"sleep": S}``,
``{"burst": [N, M_S], "window": S}`` (N DO_CHANGE_SPEED commands at once, speeds ``M_S + i /
N``, then the COMMAND_ACK results counted for S seconds, and ``bridge_drops``: the
datagrams the kernel dropped meanwhile at the bridge's socket), ``{"garbage": N}`` (N random
datagrams, none starting with a MAVLink magic byte, at the bridge's address).
"""

from __future__ import annotations

import json
import os
import random
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

from bus.telemetry.intake import port_drops  # noqa: E402


def is_ack(message) -> bool:
    """Whether ``message`` is a COMMAND_ACK."""
    return message.get_type() == "COMMAND_ACK"


def ack_of(ack) -> dict | None:
    """The fields of a COMMAND_ACK (``None`` when none came)."""
    return None if ack is None else {"command": ack.command, "result": ack.result,
                                     "result_param2": ack.result_param2}


def main(argv: list[str]) -> int:
    """Run the plan against the bridge at ``argv[0]``; print the results as JSON."""
    address, plan = argv[0], json.loads(argv[1])
    link = mavutil.mavlink_connection(address, source_system=255, source_component=190)
    if "--key" in argv:
        # --accept-any: still read the bridge's messages when our key is the wrong one
        accept = (lambda _mav, _msg_id: True) if "--accept-any" in argv else None
        link.setup_signing(bytes.fromhex(argv[argv.index("--key") + 1]), sign_outgoing=True,
                           allow_unsigned_callback=accept)
    out = {"steps": [], "statustext": [], "vfr_hud": [], "heartbeat_system": None, "sent": 0}
    start = time.monotonic()
    write = link.write

    def counted_write(buffer):  # every datagram the ground station sends, counted
        out["sent"] += 1
        return write(buffer)

    link.write = counted_write

    def bridge_drops() -> int:
        """What the kernel dropped so far of the datagrams for the bridge's socket."""
        return port_drops(next(iter(link.clients))[1]) or 0

    def pump(until: float, want=None):
        while time.monotonic() < until:
            message = link.recv_match(blocking=True, timeout=0.05)
            if message is None:
                continue
            kind = message.get_type()
            if kind == "STATUSTEXT":
                out["statustext"].append(message.text)
            elif kind == "VFR_HUD":
                out["vfr_hud"].append([time.monotonic() - start, message.airspeed])
            elif kind == "HEARTBEAT" and out["heartbeat_system"] is None:
                out["heartbeat_system"] = message.get_srcSystem()
            if want is not None and want(message):
                return message
            yield_counts.setdefault(kind, 0)
            yield_counts[kind] += 1
        return None

    for step in plan:
        yield_counts: dict[str, int] = {}
        result: dict = {"step": step}
        if "wait" in step:
            found = pump(time.monotonic() + step.get("timeout", 20),
                         lambda m, k=step["wait"]: m.get_type() == k)
            result["found"] = found is not None
        elif "active" in step:
            found = pump(time.monotonic() + step["active"],
                         lambda m: m.get_type() == "HEARTBEAT"
                         and m.system_status == mavutil.mavlink.MAV_STATE_ACTIVE)
            result["found"] = found is not None
        elif "count" in step:
            t0 = time.monotonic()
            pump(t0 + step["count"])
            result["window_s"] = time.monotonic() - t0
            result["counts"] = dict(yield_counts)
        elif "speed" in step:
            timeout = step.get("timeout", 10)
            deadline, retry_s = time.monotonic() + timeout, step.get("retry_s", timeout)
            ack, confirmation = None, 0
            while ack is None and time.monotonic() < deadline:
                link.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_DO_CHANGE_SPEED,
                                           confirmation, 0, step["speed"], -1, 0, 0, 0, 0)
                confirmation += 1
                ack = pump(min(deadline, time.monotonic() + retry_s), is_ack)
            result["ack"], result["attempts"] = ack_of(ack), confirmation
        elif "replay" in step:
            message = link.mav.command_long_encode(1, 1, mavutil.mavlink.MAV_CMD_DO_CHANGE_SPEED,
                                                   0, 0, step["replay"], -1, 0, 0, 0, 0)
            buffer = message.pack(link.mav)
            result["acks"] = []
            # the first one's answer may be slow on a loaded host; the replay's must not come
            for wait_s in (step.get("timeout", 20), 3):
                link.write(buffer)
                result["acks"].append(ack_of(pump(time.monotonic() + wait_s, is_ack)))
        elif "burst" in step:
            count, speed = step["burst"]
            drops_before = bridge_drops()
            for i in range(count):
                link.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_DO_CHANGE_SPEED, 0,
                                           0, speed + i / count, -1, 0, 0, 0, 0)
            results: dict[str, int] = {}
            deadline = time.monotonic() + step.get("window", 5.0)
            while (ack := pump(deadline, is_ack)) is not None:
                results[str(ack.result)] = results.get(str(ack.result), 0) + 1
            result["acks"], result["bridge_drops"] = results, bridge_drops() - drops_before
        elif "garbage" in step:
            rng = random.Random(3)
            firsts = [b for b in range(256) if b not in (0xFD, 0xFE)]  # no MAVLink magic
            bridge = next(iter(link.clients))  # the address the bridge sends from
            for _ in range(step["garbage"]):
                link.port.sendto(bytes([rng.choice(firsts)]) + rng.randbytes(rng.randrange(40)),
                                 bridge)
            out["sent"] += step["garbage"]
            result["sent"] = step["garbage"]
        elif "param_set" in step:
            name, value, *kind = step["param_set"]
            link.mav.param_set_send(1, 1, name.encode(), value,
                                    kind[0] if kind else mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
            reply = pump(time.monotonic() + 10, lambda m, n=name: m.get_type() == "PARAM_VALUE"
                         and m.param_id == n)
            result["value"] = None if reply is None else reply.param_value
        elif "param_list" in step:
            link.mav.param_request_list_send(1, 1)
            params: dict = {}
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline:
                reply = pump(deadline, lambda m: m.get_type() == "PARAM_VALUE")
                if reply is None:
                    break
                params[reply.param_id] = reply.param_value
                if len(params) == reply.param_count:
                    break
            result["params"] = params
        elif "sleep" in step:
            pump(time.monotonic() + step["sleep"])
        out["steps"].append(result)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
