"""``rig soak``: real rigs (separate processes over Zenoh and the CAN hub) under faults, judged.

The short soaks run in seconds; the two ``soak``-marked ones are the CI soaks of at least
5 minutes each (deselect them locally with ``-m "not soak"``); their tables are printed at
the end of the pytest output (``tests/conftest.py``).  Timing never decides a test: the
machine is shared, so the budgets may break; the report lists each breach.
"""

from __future__ import annotations

import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from bus.can_transport import socketcan_available
from bus.freshness import BEHIND_WINDOW
from tests.rig_cli import REPO, run_rig

FAULTS = "drop=0.01,burst=5,delay=2ms,jitter=1ms,duplicate=0.005,reorder=0.005,corrupt=0.005"


def _soak(tmp_path: Path, *args: str, timeout: float = 600) -> tuple[dict, int]:
    result = run_rig("soak", "--json", "--quiet", "--run-dir", str(tmp_path / "run"), *args,
                     check=False, timeout=timeout)
    assert result.returncode in (0, 1), result.stderr[-3000:]
    report = json.loads(result.stdout)  # --json: only JSON on stdout
    assert report == json.loads((tmp_path / "run" / "soak.json").read_text())
    return report, result.returncode


def _table(report: dict) -> str:
    from scripts.soak.soak_report import soak_table

    return soak_table(report)


def _check_accounting(report: dict) -> None:
    """Every frame accounted for, and the receiver's counts are the injector's faults."""
    frames = report["frames"]
    restarts = sum(1 for p in report["process_faults"] if p.get("restarted_after_s") is not None)
    assert frames["unaccounted"] == 0 and frames["unmatched"] == 0, _table(report)
    for direction in frames["per_direction"].values():
        for row in direction.values():
            injected = row["injected_in_window"]
            assert row["unaccounted"] == 0
            # loopback loses nothing by itself; a lockstep retry re-sends a dropped frame; a
            # drop after the last frame accepted shows no gap
            assert row["lost"] == (injected["dropped"] - row["resent_after_drop"]
                                   - row["dropped_unseen"])
            assert row["lost_not_injected"] == 0
            assert row["rejected"]["corrupt"] == injected["corrupted"]
            assert row["rejected"]["duplicated"] >= (injected["duplicated"]
                                                     - row["duplicated_unseen"])
            assert row["window_sent"] + row["not_listening"] == row["sent"]
            if row["node"] is not None:  # the node's own counts are the replayed ones
                node, replayed = row["node"], row["replayed_final"]
                assert node["received"] == replayed["received"]
                # the replay starts a decoder per sender process; the node keeps one and
                # resynchronizes after the restart's silence (bus.freshness.RESYNC_AFTER_S), but
                # a restarted sender's first frame that repeats the old one's last bytes
                # (same counter, constant payload: a heartbeat) stays ``duplicated`` there;
                # at most BEHIND_WINDOW + 1 per restart (before it, 4 per type were ``replayed``)
                stale = sum(node[k] - replayed[k] for k in ("replayed", "duplicated"))
                assert replayed["accepted"] - node["accepted"] == stale
                assert 0 <= stale <= (BEHIND_WINDOW + 1) * restarts
                assert node["replayed"] == replayed["replayed"]


def _check_loop(report: dict) -> None:
    """The loop held -- judged only when the timing budgets held: on this shared machine a
    starved host (stalls of 100s of ms) can upset the sampled loop, which the report shows."""
    if report["timing"]["verdict"] in ("ok", "not_applicable"):
        assert report["loop"]["ok"], report["loop"]
    elif not report["loop"]["ok"]:
        print(f"loop not judged (timing budgets broken: {report['timing']['breaches']}): "
              f"{report['loop']['final_state']['detail']}")


def _check_memory(report: dict) -> None:
    """Every node within the RSS bound; a process starved by the shared host (its loop's
    timing budgets broken) may queue frames, so there only the nodes are judged."""
    if report["timing"]["verdict"] in ("ok", "not_applicable"):
        assert report["memory"]["ok"], report["memory"]
    for p in report["memory"]["processes"]:
        if p["process"] in ("plant", "flight_computer"):
            assert p["ok"], p
        elif not p["ok"]:
            print(f"{p['process']} grew {p['growth_mb']:.1f} MB on a starved host")


def _check_records_and_memory(report: dict, processes: set[str]) -> None:
    assert report["records"]["ok"], _table(report)
    assert all(c["ok"] for c in report["records"]["checks"] if c["final"])
    assert report["flushing"]["ok"], report["flushing"]
    names = {p["process"] for p in report["memory"]["processes"]}
    assert processes <= names
    for p in report["memory"]["processes"]:
        assert p["samples"] >= 3 and p["rss_end_mb"] > 10  # a Python process, sampled


def test_a_node_s_timing_record_grows_by_12_bytes_a_step():
    """The plant keeps every step's lateness for its percentiles: at 1 kHz, as Python floats
    in lists (40 bytes a step) that alone is 21 MB from minute 1 to minute 10, past the
    soak's 10 MB bound; packed it is 12 bytes a step (6.5 MB)."""
    import tracemalloc

    from bus.runtime.stats import LatenessStats

    stats = LatenessStats(0.001)
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    for i in range(100_000):
        stats.add(1e-6 * (i % 977), i % 500 == 0)
    grown = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    print(f"LatenessStats: {grown / 100_000:.1f} bytes a step")
    assert grown < 100_000 * 16
    summary = stats.summary()
    assert summary["count"] == 100_000 and summary["overruns"] == 200


TIMING_RECORD = """
import os
import sys
import numpy as np
from bus.runtime.stats import LatenessStats
from scripts.soak.soak import rss_kb
for size in (1 << 20, 8 << 20, 30 << 20):  # a start-up's large temporaries, freed: glibc
    scratch = np.ones(size // 8)            # then keeps blocks up to their size in its heap
    del scratch
steps = int(sys.argv[1])
stats = LatenessStats(0.001)
before = rss_kb(os.getpid())
for i in range(steps):
    stats.add(1e-6 * (i % 977), i % 500 == 0)
print((rss_kb(os.getpid()) - before) / 1024)
"""


def test_a_node_s_timing_record_costs_the_process_its_packed_size():
    """The plant's process grew by the packed record and as much again: the arrays grew by
    reallocation inside the heap (past the allocator's mmap threshold, raised by the
    start-up), each move leaving a resident hole.  Its blocks are never moved now: the
    process's resident memory grows by the record's 13 bytes a step.  A fresh interpreter."""
    steps = 480_000
    result = subprocess.run([sys.executable, "-c", TIMING_RECORD, str(steps)], cwd=REPO,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    grown_mb, packed_mb = float(result.stdout), steps * 13 / 2**20
    print(f"timing record: RSS +{grown_mb:.2f} MB for {packed_mb:.2f} MB packed")
    assert grown_mb < 1.1 * packed_mb + 0.5


@pytest.mark.skipif(socketcan_available()[0], reason="this host has SocketCAN")
def test_socketcan_soak_is_refused_here_naming_af_can(tmp_path):
    result = run_rig("soak", "--transport", "socketcan", "--channel", "vcan0", "--duration",
                     "5", "--run-dir", str(tmp_path / "run"), check=False, timeout=60)
    assert result.returncode == 2
    assert "AF_CAN" in result.stderr and "vcan0" in result.stderr
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("spec, words", [("drop=2", ["drop=2", "allowed 0 .. 0.5"]),
                                         ("burst=99", ["burst=99", "allowed 1 .. 5"])])
def test_a_bad_fault_spec_is_refused_naming_the_key(tmp_path, spec, words):
    result = run_rig("soak", "--faults", spec, "--duration", "5", check=False, timeout=60)
    assert result.returncode == 2
    for word in words:
        assert word in result.stderr


def test_lockstep_faults_in_the_sender_reproduce_from_the_seed(tmp_path):
    args = ("--lockstep", "--steps", "300", "--transport", "can", "--fault-site", "sender",
            "--faults", "drop=0.01,duplicate=0.01,corrupt=0.01,reorder=0.01", "--seed", "9",
            # under load: slower retries, and the plant waits for a flight computer whose
            # start-up (imports) may take longer than the default 10 s
            "--set", "bus.lockstep.timeout_s=1.0", "--set", "bus.lockstep.peer_timeout_s=60")
    first, _ = _soak(tmp_path / "a", *args)
    second, _ = _soak(tmp_path / "b", *args)
    print(_table(first))
    for report in (first, second):
        _check_accounting(report)
        assert report["verdict"] == "pass", report["problems"]
    for name in ("fc.csv", "truth.csv"):  # lockstep: the same records, faults or not
        assert (tmp_path / "a" / "run" / name).read_bytes() == \
            (tmp_path / "b" / "run" / name).read_bytes()
    runs = [tmp_path / x / "run" for x in "ab"]
    sent = [[_payloads(r / log) for log in ("bus_plant.log", "bus_fc.log")] for r in runs]
    faults = [sorted(_fault_lines(r)) for r in runs]
    if sent[0] == sent[1]:  # the same frames sent: the same faults, frame for frame
        assert faults[0] == faults[1] and faults[0]
    else:  # a retry more in one run (a timeout under load) shifts the draws after it
        print("the runs sent different frames (a lockstep retry under load); faults not compared")


def _payloads(path: Path) -> list[str]:
    return [line.split()[2] for line in path.read_text().splitlines() if line.endswith(" T")]


def _fault_lines(run: Path) -> list[str]:
    return [line for path in run.glob("faults_*.csv") for line in
            path.read_text().splitlines()[1:]]


@pytest.mark.soak
def test_a_killed_plant_restarts_from_its_last_state(tmp_path):
    # a restarted plant takes seconds to import and compile under load: the flight computer
    # waits up to 30 s for it (bus.lockstep.peer_timeout_s) before it gives up
    report, code = _soak(tmp_path, "--duration", "30", "--kill-plant", "12", "--down", "1",
                         "--set", "bus.lockstep.peer_timeout_s=30")
    print(_table(report))
    [fault] = report["process_faults"]
    assert fault["detected"]["by"] == "flight computer holds (sensors lost)"
    assert fault["rejoined"].startswith("resumed from t=")
    assert fault["recovered"]["recovery_s"] > fault["restarted_after_s"] > 0.9
    assert [e["kind"] for e in report["events"]] == ["soak_start", "plant_kill",
                                                     "plant_restart"]
    _check_accounting(report)
    _check_records_and_memory(report, {"plant", "flight_computer", "fault_proxy"})
    _check_loop(report)
    assert code == (0 if report["verdict"] == "pass" else 1)


@pytest.mark.soak
def test_a_killed_can_hub_ends_the_run_failed_naming_the_hub(tmp_path):
    report, code = _soak(tmp_path, "--duration", "20", "--transport", "can", "--kill-hub", "8")
    print(_table(report))
    [fault] = report["process_faults"]
    assert fault["fault"] == "CAN hub killed (SIGKILL)"
    assert fault["detected"]["by"] == "rig runner (hub process ended)"
    assert 0 < fault["detected"]["after_s"] < 5
    assert fault["outcome"]["verdict"] == "failed" and fault["outcome"]["part"] == "hub"
    assert "CAN hub" in fault["outcome"]["reason"]
    assert fault["outcome"]["nodes_stopped_after_s"] < 20  # nothing hangs
    assert fault["lost"]["samples_not_run"] > 0 and fault["ok"]
    assert [e["kind"] for e in report["events"]] == ["soak_start", "hub_kill"]
    _check_accounting(report)  # every frame up to the kill
    _check_records_and_memory(report, {"plant", "flight_computer", "fault_proxy", "can_hub_fc"})
    assert report["verdict"] == "pass", report["problems"]
    assert code == 0


def test_a_hub_kill_needs_the_can_hub(tmp_path):
    result = run_rig("soak", "--kill-hub", "5", "--duration", "20", check=False, timeout=60)
    assert result.returncode == 2
    assert "--kill-hub" in result.stderr and "--transport can" in result.stderr


# The two CI soaks: at least 5 minutes each, on Zenoh with seeded transport
# faults and on the CAN hub with a flight-computer kill.  They run in the default suite (and
# .ci/run); their tables close the pytest output (tests/conftest.py).  The plant publishes its
# sensors every 10 steps (100 Hz, 5 frames per sample of T = 0.05 s): at 1 kHz each frame
# crosses three or four Python processes (plant, hub, proxy, hub, flight computer), which on a
# shared 2-core host delays the loop past its critical delay (about 50 ms) and ends the run
# diverged within minutes, before the faults it is there to judge.
CI_SOAK = ("--duration", "300", "--set", "rig.sensor_every_steps=10")
# Side by side, the two plants' SCHED_FIFO timing threads on the same CPU would starve each
# other (one spins while the other waits): the CAN soak swaps the CPUs.  It keeps the proxy
# although it injects no transport faults: the proxy's log holds every frame sent, where a
# flight computer killed with SIGKILL loses the last unflushed lines of its own bus log
# (with --fault-site sender those frames were received but matched no frame sent)
CI_SOAKS = {"zenoh": (*CI_SOAK, "--faults", FAULTS, "--seed", "14"),
            "can": (*CI_SOAK, "--transport", "can", "--kill-fc", "100", "--down", "2",
                    "--set", "rig.scheduling.plant_cpus=[0]",
                    "--set", "rig.scheduling.flight_computer_cpus=[1]")}


@pytest.fixture(scope="module")
def ci_soaks(request, tmp_path_factory):
    """The CI soaks of the selected tests, started together (about 7 minutes instead of 14
    in CI): name -> future of ``(report, exit code)``."""
    root = tmp_path_factory.mktemp("ci_soaks")
    selected = [item.name for item in request.session.items]
    wanted = {name: args for name, args in CI_SOAKS.items()
              if any(n.startswith(f"test_ci_soak_{name}") for n in selected)}
    with ThreadPoolExecutor(max_workers=len(CI_SOAKS)) as pool:
        yield {name: pool.submit(_soak, root / name, *args, timeout=1100)
               for name, args in wanted.items()}


@pytest.mark.soak
@pytest.mark.timeout(1200)
def test_ci_soak_zenoh_five_minutes_with_seeded_faults(ci_soaks, soak_reports):
    report, code = ci_soaks["zenoh"].result()
    soak_reports.append(("zenoh, 300 s, seeded transport faults", _table(report)))
    _check_accounting(report)
    sensors = report["frames"]["per_direction"]["plant->flight_computer"]["sensors"]
    for kind in ("dropped", "duplicated", "corrupted", "reordered"):
        assert sensors["injected_in_window"][kind] > 0, kind
    assert sensors["rejected"]["out_of_order"] > 0  # the reordered frames, late, not lost
    assert report["faults"]["site"] == "proxy" and report["faults"]["injected"]
    _check_records_and_memory(report, {"plant", "flight_computer", "fault_proxy"})
    _check_memory(report)
    _check_loop(report)
    assert code == (0 if report["verdict"] == "pass" else 1)


@pytest.mark.soak
@pytest.mark.timeout(1200)
def test_ci_soak_can_hub_five_minutes_with_a_flight_computer_kill(ci_soaks, soak_reports):
    report, code = ci_soaks["can"].result()
    soak_reports.append(("CAN hub, 300 s, flight computer killed at 100 s", _table(report)))
    [fault] = report["process_faults"]
    assert fault["detected"]["by"] == "plant watchdog"
    assert 0 < fault["detected"]["after_s"] < 5
    assert fault["observer_reinitialized"].startswith("observer initialized from measurements")
    assert fault["recovered"]["recovery_s"] > fault["restarted_after_s"] > 1.9
    assert fault["lost"]["samples_not_run"] > 0
    assert [e["kind"] for e in report["events"]] == ["soak_start", "fc_kill", "fc_restart"]
    _check_accounting(report)
    heard = report["frames"]["per_direction"]["plant->flight_computer"]["sensors"]
    assert heard["not_listening"] > 0  # sent while the flight computer was down
    _check_records_and_memory(report, {"plant", "flight_computer", "fault_proxy", "can_hub",
                                       "can_hub_fc"})
    _check_memory(report)
    _check_loop(report)
    assert code == (0 if report["verdict"] == "pass" else 1)


def test_flushing_allows_the_plant_s_longest_stall(tmp_path):
    """A record that did not grow for 7 s is unflushed on a host that ran the loop (limit
    5 s) or stalled it for 1.5 s, not on one that stalled the plant for 2.5 s."""
    from scripts.soak.soak_checks import flushing_check

    rows = ["t,file,bytes"] + [f"{t},truth.csv,{100 * (t if t < 10 else t + 1 if t > 15 else 9)}"
                               for t in range(20)]
    (tmp_path / "records.csv").write_text("\n".join(rows) + "\n")
    assert flushing_check(tmp_path)["files"]["truth.csv"]["max_gap_s"] == 7.0
    assert not flushing_check(tmp_path)["ok"]
    assert not flushing_check(tmp_path, stall_s=1.5)["ok"]
    assert flushing_check(tmp_path, stall_s=2.5)["ok"]


def test_flushing_allows_the_record_writers_longest_stall(tmp_path):
    """The same 7 s without growth on a host whose disk held a node's record writer for
    2.5 s in one hand-over (an ``fsync``): the host's stall, not a record left unflushed (a
    killed-plant soak under a CPU hog on each core failed with a 5.07 s gap, limit 5.02 s)."""
    from scripts.soak.soak_checks import flushing_check

    rows = ["t,file,bytes"] + [f"{t},truth.csv,{100 * (t if t < 10 else t + 1 if t > 15 else 9)}"
                               for t in range(20)]
    (tmp_path / "records.csv").write_text("\n".join(rows) + "\n")
    assert not flushing_check(tmp_path, writer_stall_s=1.5)["ok"]
    flushing = flushing_check(tmp_path, writer_stall_s=2.5)
    assert flushing["ok"] and flushing["writer_stall_s"] == 2.5


def test_the_record_writer_measures_its_longest_hand_over():
    import time as clock

    from bus.runtime.records import BackgroundWriter

    writer = BackgroundWriter()
    writer.submit(clock.sleep, 0.3)  # a stalled fsync
    writer.submit(lambda: None)
    writer.close()
    assert writer.longest_s >= 0.3


def test_truth_rows_waiting_for_a_held_writer_are_packed_and_written_as_they_were(tmp_path):
    """A record writer the host did not run for seconds (a soak's plant: 6.8 s) held the
    loop's truth rows as lists of Python floats, about 620 bytes a row, 6 MB that stayed
    resident after it caught up; packed, a row waits in 8 bytes a value.  The record is
    the same as the rows written one by one.  The plant's own path, in-process."""
    import threading
    import tracemalloc

    from bus.runtime.records import CsvLog
    from config.loader import load_config
    from config.scenario_catalog import load_scenario
    from plant_sim.node import TRUTH_RECORD_COLUMNS, PlantNode

    rows = 2000
    node = PlantNode(load_config(), load_scenario("perturbation"), tmp_path / "run", 1.0)
    held = threading.Event()
    node.writer.submit(held.wait, 60.0)  # the host does not run the writer
    x = node.plant.x
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    for k in range(rows):
        node._truth_row(k * 0.001, k, x + 1e-6 * k, 1e-5 * (k % 7), int(k % 500 == 0),
                        1000.0 + k * 0.001)
    waiting = (tracemalloc.get_traced_memory()[0] - before) / rows
    tracemalloc.stop()
    held.set()
    node.close()
    print(f"a truth row waiting for the writer: {waiting:.0f} bytes")
    assert waiting < 24 * len(TRUTH_RECORD_COLUMNS)
    with CsvLog(tmp_path / "one_by_one.csv", TRUTH_RECORD_COLUMNS) as log:
        for k in range(rows):
            u, trim_u = node.plant.u, node.plant.trim_u
            log.write([k * 0.001, *(x + 1e-6 * k).tolist(), float(u[0] - trim_u[0]),
                       float(u[1] - trim_u[1]), float(u[2]), k, 1e-5 * (k % 7),
                       int(k % 500 == 0), 1000.0 + k * 0.001])
    written = (tmp_path / "run" / "truth.csv").read_text()
    assert written == (tmp_path / "one_by_one.csv").read_text()
    first = dict(zip(TRUTH_RECORD_COLUMNS, written.splitlines()[1].split(","), strict=True))
    assert (first["k"], first["overrun"], first["lateness_s"]) == ("0", "1", "0.0")


def test_flushing_allows_the_poller_s_own_stall(tmp_path):
    """Records that grew on both sides of 5.5 s in which the poller itself took no sample (a
    CI soak at its end): nobody saw them stand still, so they were not left unflushed."""
    from scripts.soak.soak_checks import flushing_check

    times = [*range(10), 15.5, 16, 17, 18]
    rows = ["t,file,bytes"] + [f"{t},{name},{int(100 * t)}" for t in times
                               for name in ("truth.csv", "fc.csv")]
    (tmp_path / "records.csv").write_text("\n".join(rows) + "\n")
    flushing = flushing_check(tmp_path)
    assert flushing["files"]["truth.csv"]["max_gap_s"] == 6.5
    assert flushing["poller_stall_s"] == 5.5
    assert flushing["ok"]


def test_flushing_ends_with_the_plant_s_loop(tmp_path):
    """After the plant's loop ended (its truth record stops growing) a flight computer's
    record may wait for its own end: not a record left unflushed while the run went on."""
    from scripts.soak.soak_checks import flushing_check

    rows = ["t,file,bytes"]
    for t in range(20):
        rows.append(f"{t},truth.csv,{100 * min(t, 12)}")
        rows.append(f"{t},fc-restart-1/fc.csv,{100 * (min(t, 12) + (t == 19))}")
    (tmp_path / "records.csv").write_text("\n".join(rows) + "\n")
    flushing = flushing_check(tmp_path)
    assert flushing["files"]["fc-restart-1/fc.csv"]["max_gap_s"] == 1.0
    assert flushing["ok"]


def test_flushing_starts_with_the_plant_s_loop(tmp_path):
    """Until the plant's loop starts (its truth record holds only its header while the plant
    waits for the flight computer, 7.2 s in a CI soak under a CPU hog on each core) no record
    need grow; once it ran, 7 s without growth is a record left unflushed."""
    from plant_sim.node import TRUTH_RECORD_COLUMNS
    from scripts.soak.soak_checks import flushing_check

    header = ",".join(TRUTH_RECORD_COLUMNS) + "\n"
    (tmp_path / "truth.csv").write_text(header + "0," * 9 + "\n")

    def judged(rows_until) -> dict:  # the plant's rows start at t = 11 s
        rows = ["t,file,bytes"]
        for t in range(4, 30):
            rows += [f"{t},truth.csv,{len(header) + 100 * max(0, rows_until(t) - 10)}",
                     f"{t},fc.csv,{100 * max(0, t - 11)}", f"{t},bus_plant.log,{100 * t}"]
        (tmp_path / "records.csv").write_text("\n".join(rows) + "\n")
        return flushing_check(tmp_path)

    flushing = judged(lambda t: t)
    assert flushing["files"]["truth.csv"]["max_gap_s"] == 1.0 and flushing["ok"], flushing
    stood = judged(lambda t: t if not 17 < t < 25 else 17)  # no rows from 17 s to 25 s
    assert stood["files"]["truth.csv"]["max_gap_s"] == 8.0 and not stood["ok"]


def test_flushing_follows_a_restarted_plant_s_records(tmp_path):
    """The plant killed at t = 8 s and restarted: the run goes on in ``plant-restart-1/``,
    whose records are judged until its own loop ends."""
    from scripts.soak.soak_checks import flushing_check

    rows = ["t,file,bytes"]
    for t in range(20):
        rows.append(f"{t},truth.csv,{100 * min(t, 8)}")
        rows.append(f"{t},plant-restart-1/truth.csv,{100 * max(0, t - 9)}")
        rows.append(f"{t},fc.csv,{100 * t}")
    (tmp_path / "records.csv").write_text("\n".join(rows) + "\n")
    flushing = flushing_check(tmp_path)
    assert flushing["files"]["plant-restart-1/truth.csv"]["growths"] == 10
    assert flushing["files"]["fc.csv"]["growths"] == 19
    assert flushing["ok"]
