"""The soak's frame accounting is exact for any fault mix and seed.

A generated stream of frames goes through the real fault model and scheduler into a receiver's
recording; the soak's judge (:func:`scripts.soak.frame_accounting.account_direction`, which runs the
receiver's :class:`bus.codec.FrameDecoder` again over the recording) must account for every
frame, charge every loss to an injected drop and every rejection to an injected fault, and
charge every frame rejected as ``replayed`` to the fault that delivered it after a newer one
(else the verdict would blame an intruder).  One real ``rig soak`` with the most faults
the spec allows checks the same end to end.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bus.catalog import Catalog
from bus.codec import FrameEncoder
from bus.fault_spec import MAX_BURST, MAX_RATE, FaultSpec
from bus.faults import MAX_UNSEEN, FaultLog, FaultModel, FaultScheduler
from scripts.rig.run_judge import frame_alerts
from scripts.soak.frame_accounting import account_direction, fault_rows
from scripts.soak.soak_report import _fault_replays
from tests.rig_cli import run_rig

CATALOG = Catalog.from_config()
STREAM = "plant->flight_computer"
RATE = st.floats(0.0, MAX_RATE)
PERIOD_S = 1e-4
"""The stream's clock per frame sent: a whole stream is far shorter than the silence after
which a decoder resynchronizes (:data:`bus.freshness.RESYNC_AFTER_S`)."""


@st.composite
def fault_specs(draw, kinds: tuple[str, ...]) -> FaultSpec:
    """Any spec the parser accepts with these rates: each 0 .. 0.5, their sum at most 1."""
    rates = {k: draw(RATE) for k in kinds}
    total = sum(rates.values())
    if total > 1.0:  # scaled to a sum just below 1, which rounding cannot push above it
        rates = {k: v / (total * (1 + 1e-9)) for k, v in rates.items()}
    return FaultSpec(**rates, burst=draw(st.integers(1, MAX_BURST)),
                     jitter=draw(st.sampled_from([0.0, 0.0005])))


def _stream(n: int) -> list:
    """``n`` sensors frames (with a sensors_aux frame after every third), each payload one
    count from the last: no two frames of a type have the same bytes."""
    encoder = FrameEncoder(CATALOG)
    frames = []
    for i in range(n):
        frames.append(encoder.encode("sensors", {"airspeed_ft_s": 150.0 + 0.05 * i,
                                                 "pitch_rad": 0.0, "altitude_ft": 2000.0}))
        if i % 3 == 0:
            frames.append(encoder.encode("sensors_aux", {"alpha_rad": -0.5 + 3e-4 * i,
                                                         "pitch_rate_rad_s": 0.0}))
    return frames


def _through_faults(spec: FaultSpec, seed: int, frames: list, directory: Path):
    """Sent ``(t, id, data)``, received ``(t, id, data)`` and the fault log's rows.

    ``t`` is the stream's own clock (one :data:`PERIOD_S` per frame sent; a frame delivered
    is stamped with the time of the last one sent), so neither a stall of this shared host
    nor the scheduler's lag is a silence of the sender to the decoder."""
    log = FaultLog(directory / "faults.csv")
    received: list = []
    clock = [0.0]
    scheduler = FaultScheduler(
        lambda _s, ident, data: received.append((clock[0], ident, data)), log)
    model = FaultModel(spec, seed, STREAM)
    sent, listening = [], set()
    for i, frame in enumerate(frames):
        clock[0] = i * PERIOD_S
        sent.append((clock[0], frame.arbitration_id, frame.data))
        decision = model.decide(frame.arbitration_id, frame.data)
        if frame.arbitration_id not in listening:  # the receiver hears the first one
            listening.add(frame.arbitration_id)
            received.append((clock[0], frame.arbitration_id, frame.data))
            continue
        scheduler.submit(STREAM, frame.arbitration_id, decision)
    scheduler.close(drain_s=5.0)
    log.close()
    return sent, received, fault_rows([directory / "faults.csv"], STREAM)


def test_no_run_of_unseen_frames_is_longer_than_the_counter_tells():
    """At the highest rates the spec allows, a frame the receiver gets in its place (passed
    or duplicated) comes at least after every :data:`MAX_UNSEEN` others."""
    for spec in (FaultSpec(drop=0.5, corrupt=0.5, burst=MAX_BURST),
                 FaultSpec(drop=0.5, reorder=0.5), FaultSpec(corrupt=0.5, reorder=0.5)):
        model = FaultModel(spec, 3, STREAM)
        actions = [model.decide(0x120, bytes(7)).action for _ in range(20_000)]
        runs = "".join("x" if a in ("drop", "corrupt", "reorder") else "." for a in actions)
        assert max(len(r) for r in runs.split(".")) == MAX_UNSEEN, spec


@pytest.mark.parametrize("kinds", [("drop", "duplicate", "corrupt"),
                                   ("drop", "duplicate", "reorder", "corrupt")])
@settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck))
@given(data=st.data(), seed=st.integers(0, 2**31), n=st.integers(40, 400))
def test_every_frame_is_accounted_for_under_any_fault_mix(kinds, data, seed, n):
    spec = data.draw(fault_specs(kinds), label="spec")
    with tempfile.TemporaryDirectory() as directory:
        sent, received, faults = _through_faults(spec, seed, _stream(n), Path(directory))
    rows = account_direction(CATALOG, sent, faults,
                             [{"frames": received, "status": {}}], [])
    for name, row in rows.items():
        where = f"{name} under {spec} seed {seed}: {row}"
        assert row["unmatched"] == 0, where
        assert row["unaccounted"] == 0, where
        assert row["lost_not_injected"] == 0, where
        assert row["replayed_not_injected"] == 0, where
        assert row["rejected"]["corrupt"] == row["injected_in_window"]["corrupted"], where


def test_the_extreme_mix_of_the_spec_in_a_real_soak_is_all_accounted_for(tmp_path):
    """The most faults of one kind and another at once, over real processes and the proxy:
    nothing unaccounted, and no intruder blamed for what the faults did."""
    result = run_rig("soak", "--json", "--quiet", "--duration", "10", "--seed", "3",
                     "--faults", "drop=0.3,corrupt=0.2,duplicate=0.2",
                     "--run-dir", str(tmp_path / "run"), check=False, timeout=300)
    assert result.returncode in (0, 1), result.stderr[-3000:]
    report = json.loads(result.stdout)
    frames = report["frames"]
    assert frames["unaccounted"] == 0 and frames["unmatched"] == 0, frames
    for direction in frames["per_direction"].values():
        for row in direction.values():
            assert row["lost_not_injected"] == 0, row
    assert "intruder" not in (report["loop"]["reason"] or ""), report["loop"]["reason"]
    assert not any("frames" in p for p in report["problems"]), report["problems"]


def _held_first_frame(faults: dict) -> dict:
    """A receiver whose first frame overtook a held one: it hears 1, 0, 2, 3."""
    frames = _stream(4)
    sensors = [f for f in frames if f.name == "sensors"]
    sent = [(i * PERIOD_S, f.arbitration_id, f.data) for i, f in enumerate(sensors)]
    received = [(4 * PERIOD_S, sensors[i].arbitration_id, sensors[i].data) for i in (1, 0, 2, 3)]
    return account_direction(CATALOG, sent, faults, [{"frames": received, "status": {}}], [])


def test_a_replay_the_faults_delivered_is_charged_to_them_not_to_an_intruder():
    note = frame_alerts({"fc_rx": {"sensors": {"replayed": 1}}})["note"]
    summary = {"reason": f"stable: settled in 2.00 s; {note}",
               "frame_alerts": {"foreign": 0, "replayed": 1, "note": note}}
    reordered = {"plant->flight_computer": _held_first_frame({(0x120, 0): ("reorder", "")})}
    row = reordered["plant->flight_computer"]["sensors"]
    assert (row["rejected"]["replayed"], row["replayed_by_faults"]) == (1, 1)
    assert row["unaccounted"] == 0 and row["replayed_not_injected"] == 0
    reason = _fault_replays(summary, reordered)
    assert "intruder" not in reason and "1 replayed frame(s)" in reason
    assert reason.startswith("stable: settled in 2.00 s; ") and "injected faults" in reason
    # the same arrivals with no fault injected: a replay nobody sent, the note stays
    clean = {"plant->flight_computer": _held_first_frame({})}
    assert clean["plant->flight_computer"]["sensors"]["replayed_not_injected"] == 1
    assert _fault_replays(summary, clean) == summary["reason"]


def _steady(n: int, held_from: int = 0) -> list:
    """``n`` sensors frames sent, from frame ``held_from`` on of one held state: from there
    their bytes repeat with the alive counter."""
    encoder = FrameEncoder(CATALOG)
    frames = (encoder.encode("sensors", {"airspeed_ft_s": 150.0 + 0.05 * min(i, held_from),
                                         "pitch_rad": 0.0, "altitude_ft": 2000.0})
              for i in range(n))
    return [(i * PERIOD_S, f.arbitration_id, f.data) for i, f in enumerate(frames)]


def test_frames_of_a_held_state_are_matched_to_what_could_arrive():
    """A held state repeats its bytes every counter cycle, so a frame taken late has several
    candidates: a dropped one never arrived, and the second copy of a duplicated frame is
    that frame, not a later one with the same bytes."""
    sent = _steady(64)
    ident = sent[0][1]
    cycle = next(i for i in range(1, 64) if sent[i][2] == sent[0][2])
    late = (20 + cycle) * PERIOD_S  # taken after a copy of its bytes was sent, and dropped
    dropped = {(ident, 20 + cycle): ("drop", "")}
    rows = account_direction(CATALOG, sent, dropped,
                             [{"frames": [(late, ident, sent[20][2])], "status": {}}], [])
    assert rows["sensors"]["window_sent"] == 1 and rows["sensors"]["unaccounted"] == 0, rows
    sent = _steady(64, held_from=22)
    duplicated = {(ident, 25): ("duplicate", "")}
    heard = [*range(20, 26), 25, *range(26, 30)]
    received = [((30 + cycle) * PERIOD_S, ident, sent[i][2]) for i in heard]
    rows = account_direction(CATALOG, sent, duplicated, [{"frames": received, "status": {}}], [])
    assert rows["sensors"]["window_sent"] == 10 and rows["sensors"]["unaccounted"] == 0, rows
    assert rows["sensors"]["rejected"]["duplicated"] == 1, rows


def test_a_duplicate_at_either_end_of_the_window_heard_once_is_accounted_for():
    """Its other copy came before the receiver listened, or after it stopped."""
    sensors = [f for f in _stream(10) if f.name == "sensors"]
    sent = [(i * PERIOD_S, f.arbitration_id, f.data) for i, f in enumerate(sensors)]
    ident = sent[0][1]
    for heard, duplicated in ((range(3, 10), 3), (range(0, 6), 5)):
        received = [(10 * PERIOD_S, ident, sent[i][2]) for i in heard]
        rows = account_direction(CATALOG, sent, {(ident, duplicated): ("duplicate", "")},
                                 [{"frames": received, "status": {}}], [])
        row = rows["sensors"]
        assert row["unaccounted"] == 0 and row["duplicated_unseen"] == 1, row


def test_a_held_frame_in_a_new_receiver_s_backlog_is_charged_to_its_reorder():
    """A receiver that starts late takes its first frames at once, sent long before: the
    frame a reorder fault held comes behind the next one, and a copy of its bytes a counter
    cycle on was sent too.  It is the held frame (rejected ``replayed``, the fault's), not a
    gap of a cycle's frames (recorded: a 5-minute soak, "-1 unaccounted", "1 replayed")."""
    period = 0.01  # the sensors frame's, far above the matcher's slack
    sent = [(i * period, ident, data) for i, (_t, ident, data) in enumerate(_steady(64))]
    ident = sent[0][1]
    cycle = next(i for i in range(1, 64) if sent[i][2] == sent[0][2])
    held = 20
    heard = [held + 1, held, *range(held + 2, held + 11)]
    taken = (held + cycle + 0.5) * period  # after the copy of the held frame's bytes was sent
    received = [(taken, ident, sent[i][2]) for i in heard]
    rows = account_direction(CATALOG, sent, {(ident, held): ("reorder", "")},
                             [{"frames": received, "status": {}}], [])
    row = rows["sensors"]
    assert row["window_sent"] == len(heard) and row["unaccounted"] == 0, row
    assert (row["rejected"]["replayed"], row["replayed_by_faults"]) == (1, 1), row
    assert row["replayed_not_injected"] == 0, row
