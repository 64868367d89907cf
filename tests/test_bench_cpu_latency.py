"""The CPU-latency benchmark runs both settings side by side and prints its JSON."""

from __future__ import annotations

import json
import subprocess
import sys

from tests.rig_cli import REPO


def test_the_benchmark_alternates_halting_and_polling_windows(tmp_path):
    out = tmp_path / "cpu_latency.json"
    done = subprocess.run([sys.executable, "-m", "bench.bench_cpu_latency", "--rounds", "1",
                           "--window-s", "0.2", "--output", str(out)], cwd=REPO,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads(out.read_text())
    assert [w["setting"] for w in result["windows"]] == ["halt", "poll"]
    assert all(w["count"] == 200 for w in result["windows"])
    assert set(result["summary"]) == {"halt", "poll"} and result["rounds"] == 1
    assert "idle_driver" in result and result["command"].startswith("python -m bench.")
