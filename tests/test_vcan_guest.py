"""SocketCAN on a real ``vcan0``, in a throwaway qemu guest.

This host's kernel has no AF_CAN, so :mod:`tools.vcan_guest` boots Debian's kernel under qemu
and runs, with the host's ``.venv`` over the read-only root share: the tests marked
``socketcan`` (they skip on this host), a lockstep ``rig soak`` over ``socketcan``/``vcan0``
with seeded faults (injected in the sending transports) exchanging at least
:data:`LOCKSTEP_FRAMES` frames each way with 0 unaccounted, and a short real-time ``rig soak``
whose timing figures are printed, not gated (the guest is far slower than the host). Both soak
tables and the timing figures are registered with :mod:`tests.reports`, so they close the
pytest output. Where qemu cannot start the tests skip with the reason; ``HILRIG_VCAN_GUEST=0``
skips them on purpose. Results come back through a read-write share (``tmp_path``). Step
timings are printed (``pytest -s``).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from tests import reports
from tools import vcan_guest
from tools.vcan_guest import GuestUnavailable

REPO = Path(__file__).resolve().parents[1]
PYTHON = sys.executable  # the host's .venv, seen by the guest over the read-only root share
RIG = str(Path(PYTHON).with_name("rig"))
GUEST_TIMEOUT_S = 1500.0
LOCKSTEP_FRAMES = 4_000
"""Controls and sensor frames each way in the lockstep soak: under emulation a lockstep step
takes about 40 ms, and beyond a few thousand frames every further one repeats the same checks
(each kind of fault is still injected a dozen times or more each way with this seed)."""
FAULTS = "drop=0.002,burst=2,duplicate=0.005,reorder=0.005,corrupt=0.002"
"""Every kind of transport fault but delay and jitter (a lockstep step waits for each frame
anyway).  In lockstep a dropped or corrupted frame costs a retry timeout (a burst drops the
retries too), so drops and corruption are rarer than in the real-time soaks' fault mix."""
SEED = 14
SOCKETCAN = ["--transport", "socketcan", "--channel", "vcan0"]
SLOW_GUEST = [  # the guest starts Python processes in minutes when loaded: wait for them
    "--set", "rig.start_timeout_s=900", "--set", "rig.node_start_timeout_s=900",
    "--set", "bus.lockstep.peer_timeout_s=600",
    # a retry after 0.5 s (a lost frame costs that), up to 60 times (a stalled guest)
    "--set", "bus.lockstep.timeout_s=0.5", "--set", "bus.lockstep.retries=60",
]  # fmt: skip

pytestmark = [pytest.mark.slow, pytest.mark.timeout(GUEST_TIMEOUT_S + 300)]


@pytest.fixture(scope="module")
def image():
    if os.environ.get("HILRIG_VCAN_GUEST") == "0":
        pytest.skip("HILRIG_VCAN_GUEST=0")
    start = time.monotonic()
    try:
        image = vcan_guest.provision()
    except GuestUnavailable as exc:
        pytest.skip(f"vcan guest unavailable: {exc}")
    print(f"\n[vcan guest] provision ({image.version}): {time.monotonic() - start:.1f} s")
    return image


def _in_guest(image, label: str, command: list[str], rw: Path) -> vcan_guest.GuestResult:
    """Run ``command`` in the guest from the checkout, its output streamed; print timings."""
    try:
        result = vcan_guest.run_in_guest(command, cwd=REPO, rw=[rw], timeout=GUEST_TIMEOUT_S,
                                         image=image, stream=sys.stdout)
    except GuestUnavailable as exc:
        pytest.skip(f"vcan guest unavailable: {exc}")
    print(f"[vcan guest] {label}: exit {result.returncode}, boot {result.boot_s} s, "
          f"command {result.command_s} s, wall {result.wall_s:.1f} s")
    assert not result.timed_out, f"{label}: guest timed out after {GUEST_TIMEOUT_S} s"
    return result


def _rig_in_tmpfs(run_name: str, rw: Path, *args: str) -> list[str]:
    """``rig ARGS --json --quiet`` with its records in the guest's tmpfs (off the slow share);
    its JSON and the run's JSON files are copied to the read-write share."""
    run_dir = f"/tmp/{run_name}"
    rig = " ".join([RIG, *args, "--json", "--quiet", "--run-dir", run_dir])
    script = (f"{rig} > {rw}/{run_name}.json; code=$?; "
              f"cp {run_dir}/*.json {rw}/ 2>/dev/null; exit $code")
    return ["sh", "-c", script]


def _soak_report(label: str, result: vcan_guest.GuestResult, path: Path) -> dict:
    """The soak's JSON report, registered for the end of the log before anything is judged."""
    from scripts.soak.soak_report import soak_table

    try:
        report = json.loads(path.read_text())
    except (OSError, ValueError):
        pytest.fail(f"{label}: no JSON report (exit {result.returncode}):\n"
                    f"{result.output[-3000:]}")
    reports.add(f"vcan guest: {label} (guest wall {result.wall_s:.0f} s)", soak_table(report))
    return report


def _socketcan_test_files() -> list[str]:
    pattern = re.compile(r"^@pytest\.mark\.socketcan\b", re.M)
    return sorted(str(p.relative_to(REPO)) for p in (REPO / "tests").glob("test_*.py")
                  if pattern.search(p.read_text()))


def test_socketcan_tests_pass_in_the_guest(image, tmp_path):
    files = _socketcan_test_files()
    assert files, "no test is marked socketcan"
    report = tmp_path / "socketcan.xml"
    command = [PYTHON, "-m", "pytest", "--noconftest", "-p", "no:cacheprovider", "-m",
               "socketcan", "-q", "-rA", f"--junitxml={report}", *files]
    result = _in_guest(image, "socketcan tests", command, tmp_path)
    assert result.returncode == 0
    suite = ET.parse(report).getroot()
    suite = suite if suite.tag == "testsuite" else suite.find("testsuite")
    counts = {k: int(suite.get(k)) for k in ("tests", "failures", "errors", "skipped")}
    assert counts["tests"] >= 1 and counts["failures"] == counts["errors"] == 0
    assert counts["skipped"] == 0, f"SocketCAN tests skipped even with vcan0: {counts}"


def test_lockstep_soak_over_vcan0_with_seeded_faults_accounts_for_every_frame(image, tmp_path):
    sample = 0.005
    steps = LOCKSTEP_FRAMES + 50
    command = _rig_in_tmpfs("lockstep", tmp_path, "soak", "--lockstep", "--steps", str(steps),
                            *SOCKETCAN, "--faults", FAULTS, "--seed", str(SEED), *SLOW_GUEST,
                            "--set", f"controller.law.sample_time_s={sample}",
                            "--set", f"simulation.plant_step_s={sample}")
    label = f"lockstep soak, {steps} steps over vcan0, faults {FAULTS}, seed {SEED}"
    result = _in_guest(image, label, command, tmp_path)
    report = _soak_report(label, result, tmp_path / "lockstep.json")
    assert report["transport"] == "socketcan" and report["mode"] == "lockstep"
    assert report["channel"] == "vcan0" and report["faults"]["site"] == "sender"
    per_direction = report["frames"]["per_direction"]
    for direction, name in (("flight_computer->plant", "controls"),
                            ("plant->flight_computer", "sensors")):
        row = per_direction[direction][name]
        assert row["sent"] >= LOCKSTEP_FRAMES and row["accepted"] >= LOCKSTEP_FRAMES, row
    for direction, name in (("flight_computer->plant", "controls"),
                            ("plant->flight_computer", "sensors")):
        kinds = per_direction[direction][name]["injected_in_window"]
        for kind in ("dropped", "duplicated", "corrupted", "reordered"):
            assert kinds[kind] > 0, (direction, name, kind, kinds)
    unaccounted = {(d, name): row["unaccounted"] for d, rows in per_direction.items()
                   for name, row in rows.items()}
    assert set(unaccounted.values()) == {0}, unaccounted
    assert report["frames"]["unaccounted"] == report["frames"]["unmatched"] == 0
    assert report["loop"]["ok"], report["loop"]
    assert report["loop"]["verdict"] == report["loop"]["expected"], report["loop"]
    assert all(c["ok"] for c in report["records"]["checks"]), report["records"]
    # Judged on real-time runs, the memory and flushing checks measure start-up in the guest
    # (imports take minutes under emulation: past the RSS reference, and the plant's records
    # wait that long for the flight computer): reported, and the only problems allowed.
    others = [p for p in report["problems"]
              if not p.startswith(("memory:", "records: not flushed"))]
    assert not others, report["problems"]
    assert result.returncode == (0 if report["verdict"] == "pass" else 1)


def test_realtime_soak_over_vcan0_reports_its_timing(image, tmp_path):
    command = _rig_in_tmpfs("realtime", tmp_path, "soak", "--duration", "5", *SOCKETCAN,
                            *SLOW_GUEST)
    label = "real-time soak, 5 s over vcan0 (timing printed, not gated: the guest is emulated)"
    result = _in_guest(image, label, command, tmp_path)
    report = _soak_report(label, result, tmp_path / "realtime.json")
    figures = report["timing"]["figures"] or {}
    reports.add("vcan guest: real-time timing figures (not gated)",
                {"timing_verdict": report["timing"]["verdict"],
                 "breaches": report["timing"]["breaches"], "wall_s": report["wall_s"],
                 **figures})
    assert report["mode"] == "realtime" and report["transport"] == "socketcan"
    # never 2 (arguments refused); 3 when the emulated plant had not reached the end when the
    # flight computer's stop came (the run was interrupted: the guest is slow, not gated)
    ended_early = (report.get("rig_summary") or {}).get("verdict") == "interrupted"
    expected = 3 if ended_early else 0 if report["verdict"] == "pass" else 1
    assert result.returncode == expected, result.output[-2000:]
    rows = report["frames"]["per_direction"]
    accepted = {name: rows.get(direction, {}).get(name, {}).get("accepted", 0)
                for direction, name in (("flight_computer->plant", "controls"),
                                        ("plant->flight_computer", "sensors"))}
    print(f"[vcan guest] real-time frames accepted: {accepted}")
    assert min(accepted.values()) > 0, f"frames did not cross vcan0 both ways: {rows}"


def test_a_guest_that_cannot_boot_is_reported_unavailable(tmp_path):
    """qemu refusing to start (here: no kernel file) is a GuestUnavailable with qemu's words,
    which the tests above turn into a skip with that reason."""
    if shutil.which("qemu-system-x86_64") is None:
        pytest.skip("qemu-system-x86_64 is not installed")
    image = vcan_guest.GuestImage(tmp_path / "no-vmlinux", tmp_path / "no-initramfs", "none")
    with pytest.raises(GuestUnavailable, match="before the guest booted") as caught:
        vcan_guest.run_in_guest(["true"], image=image, timeout=120, cache_dir=tmp_path)
    assert "no-vmlinux" in str(caught.value)
