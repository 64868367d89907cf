"""SocketCAN on a real ``vcan0``, in a throwaway qemu guest.

This host's kernel has no AF_CAN, so :mod:`scripts.vcan_guest` boots Debian's kernel under qemu
and runs, with the host's ``.venv`` over the read-only root share: the tests marked
``socketcan`` (they skip on this host), a lockstep rig over ``socketcan``/``vcan0`` exchanging
at least 10^4 frames each way, and a short real-time rig whose timing figures are printed, not
gated (the guest is far slower than the host).  Where qemu cannot start the tests skip with the
reason; ``HILRIG_VCAN_GUEST=0`` skips them on purpose.  Results come back through a read-write
share (``tmp_path``).  Step timings are printed (``pytest -s`` shows them).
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

from scripts import vcan_guest
from scripts.vcan_guest import GuestUnavailable

REPO = Path(__file__).resolve().parents[1]
PYTHON = sys.executable  # the host's .venv, seen by the guest over the read-only root share
RIG = str(Path(PYTHON).with_name("rig"))
GUEST_TIMEOUT_S = 1500.0
LOCKSTEP_FRAMES = 10_000
SOCKETCAN = [
    "--set", "bus.can.interface=socketcan", "--set", "bus.can.channel=vcan0",
    "--set", "bus.can.start_hub=false",
]  # fmt: skip
SLOW_GUEST = [  # the guest starts Python processes in tens of seconds: wait for them
    "--set", "rig.start_timeout_s=900", "--set", "bus.lockstep.timeout_s=2.0",
    "--set", "bus.lockstep.retries=30", "--set", "bus.lockstep.peer_timeout_s=600",
    "--set", "bus.recording.enabled=false",  # every frame logged costs ~0.1 ms in the guest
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


def _rig_up(run_name: str, rw: Path, *args: str) -> list[str]:
    """``rig up --json`` into the guest's tmpfs (records stay off the slow share); the
    summary is copied to the read-write share."""
    run_dir = f"/tmp/{run_name}"
    rig = " ".join([RIG, "up", "--json", "--quiet", "--run-dir", run_dir, *SOCKETCAN, *args])
    script = (f"{rig} > {rw}/{run_name}.json; code=$?; "
              f"cp {run_dir}/*.json {rw}/ 2>/dev/null; exit $code")
    return ["sh", "-c", script]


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


def test_lockstep_over_vcan0_exchanges_ten_thousand_frames_each_way(image, tmp_path):
    sample = 0.005
    steps = LOCKSTEP_FRAMES + 100
    command = _rig_up("lockstep", tmp_path, "--lockstep", "--transport", "can",
                      "--duration", f"{steps * sample:g}", *SLOW_GUEST,
                      "--set", f"controller.law.sample_time_s={sample}",
                      "--set", f"simulation.plant_step_s={sample}")
    result = _in_guest(image, f"lockstep {steps} steps over vcan0", command, tmp_path)
    summary = json.loads((tmp_path / "lockstep.json").read_text())
    print(json.dumps({k: summary.get(k) for k in ("verdict", "reason", "wall_s", "timing",
                                                  "frames", "node_verdicts")}, indent=1))
    assert result.returncode == 0, summary.get("reason")
    assert summary["transport"] == "can" and summary["mode"] == "lockstep"
    frames = summary["frames"]
    for direction, name in (("plant_rx", "controls"), ("fc_rx", "sensors")):
        counts = frames[direction][name]
        assert counts["accepted"] >= LOCKSTEP_FRAMES, (direction, counts)
        assert counts["lost"] == counts["corrupt"] == 0, (direction, counts)
    verdicts = {node: v["verdict"] for node, v in summary["node_verdicts"].items()}
    assert verdicts == {"plant": "completed", "flight_computer": "completed"}


def test_realtime_over_vcan0_reports_its_timing(image, tmp_path):
    command = _rig_up("realtime", tmp_path, "--transport", "can", "--duration", "5",
                      *SLOW_GUEST)
    result = _in_guest(image, "real time 5 s over vcan0", command, tmp_path)
    summary = json.loads((tmp_path / "realtime.json").read_text())
    figures = {k: summary.get(k) for k in ("verdict", "reason", "timing_verdict",
                                           "timing_reasons", "timing", "wall_s")}
    print("[vcan guest] real-time figures (not gated; the guest is emulated):")
    print(json.dumps(figures, indent=1))
    assert summary["mode"] != "lockstep"
    assert result.returncode in (0, 1, 3), result.output[-2000:]  # 2: arguments refused
    frames = summary.get("frames", {})
    accepted = {direction: frames.get(direction, {}).get(name, {}).get("accepted", 0)
                for direction, name in (("plant_rx", "controls"), ("fc_rx", "sensors"))}
    print(f"[vcan guest] real-time frames accepted: {accepted}")
    assert min(accepted.values()) > 0, f"frames did not cross vcan0 both ways: {frames}"


def test_a_guest_that_cannot_boot_is_reported_unavailable(tmp_path):
    """qemu refusing to start (here: no kernel file) is a GuestUnavailable with qemu's words,
    which the tests above turn into a skip with that reason."""
    if shutil.which("qemu-system-x86_64") is None:
        pytest.skip("qemu-system-x86_64 is not installed")
    image = vcan_guest.GuestImage(tmp_path / "no-vmlinux", tmp_path / "no-initramfs", "none")
    with pytest.raises(GuestUnavailable, match="before the guest booted") as caught:
        vcan_guest.run_in_guest(["true"], image=image, timeout=120, cache_dir=tmp_path)
    assert "no-vmlinux" in str(caught.value)
