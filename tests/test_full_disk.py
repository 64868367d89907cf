"""A full or a read-only run directory: the cause named in one line, the nodes stopped, the
summary printed when it cannot be written, exit code 1 (``failed``), no traceback.

The tests mount their own small tmpfs (they run as root) and unmount it even on failure.
"""

from __future__ import annotations

import subprocess
import uuid
from pathlib import Path

import pytest

from tests.rig_cli import run_rig, zenoh_sets


def _mount(path: Path, options: str) -> None:
    path.mkdir(parents=True, exist_ok=True)
    result = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)],
                            capture_output=True, text=True)
    if result.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {result.stderr.strip()}")


@pytest.fixture
def small_disk(tmp_path):
    """A 200 kB tmpfs, unmounted after the test."""
    path = tmp_path / f"disk-{uuid.uuid4().hex[:6]}"
    _mount(path, "size=200k")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


@pytest.fixture
def read_only_dir(tmp_path):
    """An existing, empty run directory on a read-only tmpfs, unmounted after the test."""
    path = tmp_path / f"ro-{uuid.uuid4().hex[:6]}"
    _mount(path, "size=1m")
    try:
        (path / "run").mkdir()
        subprocess.run(["mount", "-o", "remount,ro", str(path)], check=True)
        yield path / "run"
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


def test_full_disk_names_its_cause_stops_the_nodes_and_prints_the_summary(small_disk):
    run_dir = small_disk / "run"
    result = run_rig("up", "--duration", "20", "--quiet", "--run-dir", str(run_dir),
                     *zenoh_sets(), check=False, timeout=240)
    print(result.stdout, result.stderr)
    assert result.returncode == 1, result.stderr
    assert "Traceback" not in result.stderr + result.stdout
    verdict = next(line for line in result.stdout.splitlines() if line.startswith("verdict"))
    assert verdict.startswith("verdict   failed: run records: no space left on device "
                              f"writing {run_dir}"), verdict
    assert f"no space left on device writing {run_dir / 'summary.json'}" in result.stderr
    assert "t=20.000" not in result.stdout  # stopped, not run to the end


def test_read_only_run_directory_is_refused_in_one_line(read_only_dir):
    for args in (["up", "--duration", "1", "--quiet", *zenoh_sets()],
                 ["simulate", "--duration", "1"]):
        result = run_rig(*args, "--run-dir", str(read_only_dir), check=False, timeout=240)
        assert result.returncode == 1, result.stderr
        lines = result.stderr.strip().splitlines()
        assert lines == [f"rig {args[0]}: error: read-only file system writing "
                         f"{read_only_dir / 'config.json'}"], result.stderr
