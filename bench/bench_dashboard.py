"""What an open dashboard costs the plant: ``rig up`` with and without the page, alternating.

The host's stalls vary from minute to minute, so ``--windows`` rounds alternate two windows
of ``--window-s`` simulated seconds (real time, default settings, free ports):

* **plain**: ``rig up``;
* **page**: ``rig up --dashboard`` with the page open in a headless Chromium
  (:mod:`tools.browser`, its processes off the plant's CPUs as the dashboard's are) from
  before the nodes start to the end.

Each window's plant-step figures come from its ``summary.json``; the page window also gives
the CPU share (CPU seconds per wall second, over the run) of the dashboard process, of the
browser and of ``rig up`` itself, the rows the page received, the updates it received per
second from its first rows to its last update and over the second half of that
(``dashboard.update_hz`` says the page kept up) and its canvas clears per second (each of
its nine charts clears its two canvas layers on every redraw: about 180 a second at 10
updates a second).  The goals, in every round: the page window's overrun fraction is at most
the plain window's plus 0.1 percentage point, and the page received at least 10 updates a
second.
It prints one JSON line (``--output FILE`` also writes it, :mod:`bench.results_file`).

Run: ``python -m bench.bench_dashboard [--windows 3] [--window-s 20]`` (needs ``chromium``
and ``chromium-driver``, installed with apt-get when missing).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench.results_file import add_output_option, host, publish
from bus.ports import free_port
from bus.runtime.os_scheduling import housekeeping_cpus
from config import load_config
from tools.browser import browser_cpu_s, open_browser, pin_browser, process_cpu_s

ROOT = Path(__file__).resolve().parents[1]
GOAL_PP = 0.1
"""Most the page may add to the plant's overrun fraction [percentage points]."""
GOAL_UPDATES_HZ = 10.0
"""Fewest updates a second the page must receive, from its first rows to its last update."""
REDRAWS_JS = """
const rows = window.Bokeh && Bokeh.documents && Bokeh.documents[0] &&
             Bokeh.documents[0].get_model_by_name('rows');
if (!rows) return false;
if (window.__clears === undefined) {
  window.__clears = 0;
  window.__updates = 0;
  const proto = CanvasRenderingContext2D.prototype, clear = proto.clearRect;
  proto.clearRect = function() { window.__clears++; return clear.apply(this, arguments); };
  rows.streaming.connect(() => window.__updates++);
}
return true;"""
"""Counts the page's canvas clears (each chart clears its canvas on every redraw) and the
updates its chart source received (``streaming``)."""
COUNTS_JS = "return [window.__clears || 0, performance.now(), window.__updates || 0];"
"""The counts so far, with the page's clock [ms]."""
FIGURES = ("count", "overruns", "overrun_fraction", "p50_s", "p99_s", "p999_s", "max_s")


def _rig(run_dir: Path, duration_s: float, port: int | None) -> subprocess.Popen:
    command = [sys.executable, "-m", "scripts.cli", "up", "--quiet", "--json", "--free-ports",
               "--run-dir", str(run_dir), "--duration", repr(duration_s)]
    if port is not None:
        command += ["--dashboard", "--port", str(port)]
    return subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def _summary(process: subprocess.Popen, duration_s: float) -> dict:
    out, err = process.communicate(timeout=duration_s + 600)
    if process.returncode not in (0,):
        raise RuntimeError(f"rig up exited {process.returncode}: {err.strip()[-2000:]}")
    return json.loads(out)


def _figures(summary: dict) -> dict:
    step = summary["timing"]["plant_step"]
    return {**{key: step.get(key) for key in FIGURES}, "verdict": summary["verdict"],
            "timing_verdict": summary["timing_verdict"],
            "fc_jitter_p99_s": (summary["timing"].get("fc_sample") or {}).get("p99_s")}


def plain_window(run_dir: Path, duration_s: float) -> dict:
    """``rig up`` alone: its plant-step figures."""
    return _figures(_summary(_rig(run_dir, duration_s, None), duration_s))


def page_window(run_dir: Path, duration_s: float, browser) -> dict:
    """``rig up --dashboard`` with the page open: plant figures, CPU shares, rows seen."""
    port = free_port()
    rig = _rig(run_dir, duration_s, port)
    url = f"http://127.0.0.1:{port}/"
    deadline = time.monotonic() + 120
    pid = None
    while pid is None:  # the dashboard is up once its status names its pid
        try:
            pid = json.loads((run_dir / "dashboard_status.json").read_text())["pid"]
        except (OSError, ValueError, KeyError):
            if time.monotonic() > deadline or rig.poll() is not None:
                raise RuntimeError(f"no dashboard in {run_dir}") from None
            time.sleep(0.2)
    started, rig_cpu, dash_cpu, page_cpu = (time.monotonic(), process_cpu_s(rig.pid),
                                           process_cpu_s(pid), browser_cpu_s(browser))
    browser.get(url)
    counted, counts = False, []  # COUNTS_JS every half second, once counting
    rows, ended, cpu = 0, started, (rig_cpu, dash_cpu, page_cpu)
    while rig.poll() is None:
        if not counted:  # count the charts' redraws (each clears its canvas) once loaded
            counted = browser.execute_script(REDRAWS_JS)
        ended = time.monotonic()
        cpu = tuple(max(a, b) for a, b in zip(cpu, (  # a process gone reads 0
            process_cpu_s(rig.pid), process_cpu_s(pid), browser_cpu_s(browser)), strict=True))
        rows = browser.execute_script(
            "const d = window.Bokeh && Bokeh.documents[0];"
            "const s = d && d.get_model_by_name('rows'); return s ? s.get_length() : 0;") or rows
        if counted:
            counts.append(browser.execute_script(COUNTS_JS))
        time.sleep(0.5)
    wall = max(1e-9, ended - started)
    browser.get("about:blank")  # no page left trying to reconnect during the next window
    summary = _summary(rig, duration_s)
    while len(counts) > 1 and counts[-1][2] == counts[-2][2]:  # the rig stopping: no updates
        counts.pop()
    return {**_figures(summary), "rows_on_page": rows,
            "canvas_clears_per_s": _rate(counts, 0), "updates_per_s": _rate(counts, 2),
            "updates_per_s_second_half": _rate(counts[len(counts) // 2:], 2),
            "cpu_share": {"dashboard": (cpu[1] - dash_cpu) / wall,
                          "browser": (cpu[2] - page_cpu) / wall,
                          "rig_up": (cpu[0] - rig_cpu) / wall}}


def _rate(counts: list, index: int) -> float | None:
    """Per second of the page's clock, the growth of ``counts``' ``index``-th count."""
    if len(counts) < 2 or counts[-1][1] <= counts[0][1]:
        return None
    return (counts[-1][index] - counts[0][index]) / ((counts[-1][1] - counts[0][1]) / 1e3)


def measure(windows: int, window_s: float) -> dict:
    """Alternate the two windows ``windows`` times; figures per round and the verdict."""
    browser = open_browser()
    pin_browser(browser, housekeeping_cpus(list(load_config().rig.scheduling.plant_cpus)))
    browser.set_script_timeout(60)
    rounds = []
    try:
        with tempfile.TemporaryDirectory(prefix="bench_dashboard_") as tmp:
            for index in range(windows):
                plain = plain_window(Path(tmp) / f"plain{index}", window_s)
                page = page_window(Path(tmp) / f"page{index}", window_s, browser)
                rounds.append(one_round(index, plain, page))
                added = rounds[-1]["added_overrun_pp"]
                print(f"round {index}: plain {plain['overruns']} overruns, page "
                      f"{page['overruns']} ({added:+.3f} pp), dashboard "
                      f"{page['cpu_share']['dashboard']:.1%} CPU, browser "
                      f"{page['cpu_share']['browser']:.1%}", file=sys.stderr, flush=True)
    finally:
        browser.quit()
    return judge(rounds, windows, window_s)


GOAL = "page_adds_at_most_0.1_pp_every_round"
"""The cost goal's name in the result's ``met`` mapping (as every benchmark's, for ``rig
bench`` and the docs' results page)."""
UPDATES_GOAL = "page_receives_at_least_10_updates_per_s_every_round"
"""The update-rate goal's name in ``met``."""


def one_round(index: int, plain: dict, page: dict) -> dict:
    """One round's windows, what the page added to the plant's overrun fraction [pp] and
    whether each goal was met."""
    added = 100 * ((page["overrun_fraction"] or 0) - (plain["overrun_fraction"] or 0))
    return {"round": index, "plain": plain, "page": page, "added_overrun_pp": added,
            "met": added <= GOAL_PP,
            "updates_met": (page.get("updates_per_s") or 0.0) >= GOAL_UPDATES_HZ}


def judge(rounds: list[dict], windows: int, window_s: float) -> dict:
    """The result of the measured rounds: the goal, per round and for all of them."""
    shares = [r["page"]["cpu_share"] for r in rounds]
    return {"benchmark": "dashboard", "windows": windows, "window_s": window_s,
            "goal": f"page window overruns <= plain window + {GOAL_PP} percentage point and "
                    f"page updates >= {GOAL_UPDATES_HZ:g} per second, every round",
            "per_round": rounds,
            "met": {GOAL: all(r["met"] for r in rounds),
                    UPDATES_GOAL: all(r["updates_met"] for r in rounds)},
            "worst_added_overrun_pp": max(r["added_overrun_pp"] for r in rounds),
            "dashboard_cpu_share_max": max(s["dashboard"] for s in shares),
            "browser_cpu_share_max": max(s["browser"] for s in shares),
            "page_updates_per_s_min": min((r["page"].get("updates_per_s") or 0.0)
                                          for r in rounds),
            "page_updates_per_s_second_half_min": min(
                (r["page"].get("updates_per_s_second_half") or 0.0) for r in rounds)}


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, measure, print one JSON line."""
    parser = argparse.ArgumentParser(prog="python -m bench.bench_dashboard",
                                     description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--windows", type=int, default=3, help="rounds of two (default 3)")
    parser.add_argument("--window-s", type=float, default=20.0, help="seconds per window")
    add_output_option(parser)
    args = parser.parse_args(argv)
    if args.windows < 1 or args.window_s <= 0:
        parser.error("--windows must be >= 1 and --window-s > 0")
    started = host()
    publish(measure(args.windows, args.window_s), started, "bench.bench_dashboard", argv,
            args.output)
    return 0


if __name__ == "__main__":
    sys.exit(main())
