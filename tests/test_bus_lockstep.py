"""Lockstep protocol across two OS processes: determinism, recovery, dead peers."""

from __future__ import annotations

import json
import subprocess
import sys
import threading

import pytest

from bus.backends import open_transport
from bus.can_hub import CanHub
from bus.catalog import Catalog, sensor_frames
from bus.errors import BusError, PeerSilentError
from bus.lockstep import LockstepClient, LockstepServer
from config.bus_schema import BusConfig
from tests.bus_loopback import REPO, FaultyTransport, can_config, python_command, zenoh_config

pytestmark = pytest.mark.timeout(120)

INITIAL = {"airspeed_ft_s": 190.66, "pitch_rad": 0.0, "altitude_ft": 2000.0,
           "alpha_rad": 0.0, "pitch_rate_rad_s": 0.0}
STEPS = 30


FULL_STATE = sensor_frames("full_state")
"""The frames of an answer in these tests (both sensor frames), unless a test names others."""


def _server(transport, catalog: Catalog, config: BusConfig,
            frames=FULL_STATE) -> LockstepServer:
    """A server with ``frames`` and ``bus.lockstep``'s peer timeout."""
    return LockstepServer(transport, catalog, frames, config.lockstep.peer_timeout_s)


def _client(transport, catalog: Catalog, config: BusConfig,
            frames=FULL_STATE) -> LockstepClient:
    """A client with ``frames`` and ``bus.lockstep``'s timeout and retries."""
    ls = config.lockstep
    return LockstepClient(transport, catalog, frames, ls.timeout_s, ls.retries)


def toy_plant(k: int, controls: dict) -> dict:
    """A deterministic stand-in for the aircraft (no physics here on purpose)."""
    return {"airspeed_ft_s": 190.66 + 20.0 * controls["throttle"] - 0.1 * k,
            "pitch_rad": 0.5 * controls["elevator_rad"], "altitude_ft": 2000.0 + 3.0 * k,
            "alpha_rad": 0.01 * k, "pitch_rate_rad_s": -0.02 * k}


def controls_of(k: int, sensors: dict) -> dict:
    return {"elevator_rad": 0.02 * ((k % 7) - 3), "flap_rad": 0.0,
            "throttle": 0.275 + 0.001 * (sensors["altitude_ft"] - 2000.0)}


def plant_main(config_json: str, drop_reply_of_step: str) -> int:
    """The plant process: serves lockstep; optionally drops its first reply for one step."""
    config = BusConfig.model_validate_json(config_json)
    catalog = Catalog.from_config(config)
    with open_transport(config, "plant") as transport:
        sensors_id = catalog.frame("sensors").frame_id
        drop = int(drop_reply_of_step)
        # one sensors frame per answer: the answer to step k is sensors #(k + 1) (#0: start)
        wire = FaultyTransport(transport, drop_ids={sensors_id: {drop + 1}} if drop >= 0 else {})
        server = _server(wire, catalog, config)
        steps = server.serve(toy_plant, INITIAL)
        print(json.dumps({"steps": steps, "repeats": server.repeats,
                          "dropped": wire.dropped}), flush=True)
    return 0


def start_plant(config: BusConfig, drop_reply_of_step: int = -1) -> subprocess.Popen:
    code = ("import sys; from tests.test_bus_lockstep import plant_main; "
            "sys.exit(plant_main(*sys.argv[1:]))")
    return subprocess.Popen(python_command(code, config.model_dump_json(),
                                           str(drop_reply_of_step)),
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def run_client(config: BusConfig, steps: int = STEPS,
               drop_request_of_step: int = -1) -> tuple[list[dict], LockstepClient]:
    catalog = Catalog.from_config(config)
    with open_transport(config, "flight_computer") as inner:
        controls_id = catalog.frame("controls").frame_id
        # one controls frame per request: the request of step k is controls #k
        drop = {controls_id: {drop_request_of_step}} if drop_request_of_step >= 0 else {}
        transport = FaultyTransport(inner, drop_ids=drop)
        client = _client(transport, catalog, config)
        sensors = client.start()
        trace = [sensors]
        for k in range(steps):
            sensors = client.exchange(k, controls_of(k, sensors))
            trace.append(sensors)
        client.stop()
    return trace, client


def finish(plant: subprocess.Popen) -> dict:
    out, err = plant.communicate(timeout=30)
    assert plant.returncode == 0, err
    return json.loads(out.strip().splitlines()[-1])


def lockstep_config(base: BusConfig, **lockstep) -> BusConfig:
    settings = {"timeout_s": 0.3, "retries": 20, "peer_timeout_s": 30.0, **lockstep}
    return base.model_copy(update={"lockstep": base.lockstep.model_copy(update=settings)})


def test_lockstep_is_deterministic_and_recovers_from_a_dropped_frame_over_zenoh():
    clean_config = lockstep_config(zenoh_config())
    plant = start_plant(clean_config)
    try:
        clean, _ = run_client(clean_config)
        clean_report = finish(plant)
    finally:
        plant.kill()
    lossy_config = lockstep_config(zenoh_config())
    plant = start_plant(lossy_config, drop_reply_of_step=5)
    try:
        lossy, lossy_client = run_client(lossy_config, drop_request_of_step=9)
        lossy_report = finish(plant)
    finally:
        plant.kill()
    assert lossy == clean  # bit for bit, despite the losses
    # (retries of the start handshake while the plant boots are not answered: no repeats)
    assert clean_report["steps"] == STEPS and clean_report["dropped"] == 0
    assert lossy_report["dropped"] == 1 and lossy_client.transport.dropped == 1
    assert lossy_client.retries_used >= 2  # the lost answer of step 5, the lost request of 9
    assert lossy_report["repeats"] >= 1  # the retried request was answered from the cache
    assert lossy_report["steps"] == STEPS  # the plant was never stepped twice
    assert set(clean[-1]) == set(INITIAL)
    # the repeated answer of step 5 reached the flight computer's decoder as a duplicate of
    # its sensors_aux frame (its sensors frame was the one lost): counted, not absorbed
    assert lossy_client.decoder.stats["sensors_aux"]["duplicated"] >= 1
    catalog = Catalog.from_config(clean_config)
    expected = catalog.quantize("sensors", toy_plant(STEPS - 1, controls_of(STEPS - 1,
                                                                             clean[-2])))[0]
    assert {k: clean[-1][k] for k in expected} == expected


def test_lockstep_over_the_can_hub():
    with CanHub() as hub:
        config = lockstep_config(can_config(hub.port))
        plant = start_plant(config)
        try:
            trace, _client = run_client(config, steps=10)
            report = finish(plant)
        finally:
            plant.kill()
    assert report["steps"] == 10 and len(trace) == 11


def test_dead_plant_is_reported_with_side_frame_and_step():
    config = lockstep_config(zenoh_config(), timeout_s=0.1, retries=3)
    catalog = Catalog.from_config(config)
    plant = start_plant(config)
    try:
        with open_transport(config, "flight_computer") as transport:
            client = _client(transport, catalog, config)
            sensors = client.start()
            for k in range(3):
                sensors = client.exchange(k, controls_of(k, sensors))
            plant.kill()
            plant.wait(timeout=10)
            with pytest.raises(PeerSilentError) as info:
                client.exchange(3, controls_of(3, sensors))
    finally:
        plant.kill()
    message = str(info.value)
    assert "plant" in message and "sensors" in message and "step 4" in message
    assert "4 attempts" in message


def test_silent_flight_computer_is_reported_by_the_plant():
    config = lockstep_config(zenoh_config(), peer_timeout_s=1.0)
    catalog = Catalog.from_config(config)
    errors: list[BaseException] = []
    with open_transport(config, "plant") as plant_transport, open_transport(
        config, "flight_computer"
    ) as fc_transport:
        server = _server(plant_transport, catalog, config)

        def serve() -> None:
            try:
                server.serve(toy_plant, INITIAL)
            except PeerSilentError as exc:
                errors.append(exc)

        thread = threading.Thread(target=serve, daemon=True)
        thread.start()
        client = _client(fc_transport, catalog, config)
        sensors = client.start()
        client.exchange(0, controls_of(0, sensors))
        thread.join(timeout=30)  # the flight computer now says nothing
    assert not thread.is_alive()
    (error,) = errors
    assert "flight_computer" in str(error) and "controls" in str(error)
    assert "step 1" in str(error)


def test_a_skipped_step_is_refused_on_both_sides():
    config = lockstep_config(zenoh_config())
    frames = sensor_frames("observer")
    catalog = Catalog.from_config(config)
    errors: list[BaseException] = []
    with open_transport(config, "plant") as plant_transport, open_transport(
        config, "flight_computer"
    ) as fc_transport:
        server = _server(plant_transport, catalog, config, frames)

        def serve() -> None:
            try:
                server.serve(toy_plant, INITIAL)
            except BusError as exc:
                errors.append(exc)

        thread = threading.Thread(target=serve, daemon=True)
        thread.start()
        client = _client(fc_transport, catalog, config, frames)
        sensors = client.start()
        sensors = client.exchange(0, controls_of(0, sensors))
        with pytest.raises(BusError, match="steps must follow one another"):
            client.exchange(2, controls_of(2, sensors))  # the client refuses a gap itself
        # a request whose alive counter skips one (a second flight computer, say)
        fc_transport.send(client.encoder.encode("controls", controls_of(1, sensors),
                                                counter=(client.encoder._counters["controls"]
                                                         + 3) % 16))
        thread.join(timeout=30)
    assert not thread.is_alive()
    (error,) = errors
    assert "alive counter" in str(error) and "steps must follow one another" in str(error)


def test_server_stops_on_event():
    config = lockstep_config(zenoh_config())
    catalog = Catalog.from_config(config)
    stop = threading.Event()
    stop.set()
    with open_transport(config, "plant") as transport:
        assert _server(transport, catalog, config).serve(
            toy_plant, INITIAL, stop
        ) == 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-q"]))
