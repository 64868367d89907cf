"""The soak's checks of what the run left: memory, records, flushing, the loop at the end.

Memory
    Each process's RSS growth from its reference sample (minute 1, or three quarters of the
    process's life when shorter: its start-up is not growth) to its last sample, against
    ``--rss-bound-mb``.
Records
    truth rows = plant steps, FC rows = samples (per flight-computer process), bus log frames
    sent = the node's sent counter; and how long each record went without growing.
"""

from __future__ import annotations

import csv
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from bus.recording import read_candump
from bus.runtime.records import count_rows, read_tail
from config.verdicts import NODE_BROKE
from scripts.rig.node_processes import read_json

FLUSH_LIMIT_S = 5.0
"""A record that went longer without growing while its node ran was not flushed as it went."""
BOUNDED_FACTOR = 10.0
"""The soak's loop criterion: within this many settle bands of the set point at the end."""
STEADY_RECORDS = ("truth.csv", "fc.csv", "bus_plant.log")
"""Records that grow every step or sample whatever the peer does (the flushing check); the
others (``controls_rx.csv``, the flight computer's bus log, the proxy's logs) stop growing
while a peer is down or the flight computer holds."""


def status_of(path: Path) -> dict:
    """A node's status (or any JSON record) as a dict: empty if missing or half written."""
    return read_json(path) or {}


def rss_growth(run_dir: Path, opts) -> dict:
    series: dict[tuple[str, int], list] = defaultdict(list)
    path = run_dir / "rss.csv"
    if path.exists():
        with path.open(newline="") as handle:
            for row in csv.DictReader(handle):
                series[(row["process"], int(row["pid"]))].append((float(row["t"]),
                                                                  int(row["rss_kb"])))
    out = []
    for (name, pid), samples in series.items():
        first_t, last_t = samples[0][0], samples[-1][0]
        ref_t = first_t + min(opts.rss_from_s, 0.75 * (last_t - first_t))
        ref = next(s for s in samples if s[0] >= ref_t)
        growth_mb = (samples[-1][1] - ref[1]) / 1024
        out.append({"process": name, "pid": pid, "samples": len(samples),
                    "from_s": ref[0], "to_s": last_t, "rss_from_mb": ref[1] / 1024,
                    "rss_end_mb": samples[-1][1] / 1024, "rss_max_mb": max(s[1] for s in
                                                                          samples) / 1024,
                    "growth_mb": growth_mb, "ok": growth_mb < opts.rss_bound_mb})
    return {"bound_mb": opts.rss_bound_mb, "reference": f"{opts.rss_from_s:g} s (or 3/4 of "
            f"a shorter process life)", "processes": out,
            "ok": bool(out) and all(p["ok"] for p in out)}


def _poller_stall(sizes: dict[str, list]) -> float:
    """How much longer than its usual period the poller of ``records.csv`` once went
    without looking (its longest interval less the median one)."""
    times = np.unique([t for samples in sizes.values() for t, _ in samples])
    if times.size < 3:
        return 0.0
    intervals = np.diff(times)
    return max(0.0, float(intervals.max() - np.median(intervals)))


def _header_bytes(path: Path) -> int:
    """The size of a record's header line (0 for a record not there)."""
    try:
        with path.open("rb") as handle:
            return len(handle.readline())
    except OSError:
        return 0


def flushing_check(run_dir: Path, stall_s: float = 0.0, writer_stall_s: float = 0.0) -> dict:
    """The longest time each steady record went without growing while the plant's loop ran
    (from its truth record's first rows to their last growth), against
    :data:`FLUSH_LIMIT_S` plus the longest of ``stall_s``, the plant's longest
    stall (a record cannot grow while the host does not run its loop: that is timing,
    reported as such), ``writer_stall_s``, the nodes' record writers' longest hand-over (a
    disk that stalled an ``fsync``, a host that did not run the writer: the host's, reported
    as such), and the poller's own longest stall (a record that grew on both sides of a time
    nobody looked is no evidence of a record left unflushed)."""
    sizes: dict[str, list] = defaultdict(list)
    path = run_dir / "records.csv"
    if path.exists():
        with path.open(newline="") as handle:
            for row in csv.DictReader(handle):
                sizes[row["file"]].append((float(row["t"]), int(row["bytes"])))
    poller_stall = _poller_stall(sizes)
    truths = {name: samples for name, samples in sizes.items() if name.endswith("truth.csv")}
    # the plant's loop starts the run: until a truth record holds rows (its header alone
    # while the plant waits for the flight computer's start) nothing need grow
    with_rows = [t for name, samples in truths.items() for t, b in samples
                 if b > _header_bytes(run_dir / name)]
    first_rows = min(with_rows) if with_rows else -math.inf
    # from the last look before them, so that their arrival is a growth
    start = max((t for samples in truths.values() for t, _ in samples if t < first_rows),
                default=-math.inf)
    # the plant's loop ends the run: after its truth record stops growing the others may too
    # (the last growth of any plant's truth record: a restarted plant's included)
    grew_truth = [t for samples in truths.values()
                  for (t, b), (_, b0) in zip(samples[1:], samples[:-1], strict=True) if b > b0]
    end = max(grew_truth) if grew_truth else float("inf")
    out = {}
    for name, samples in sizes.items():
        if not name.endswith(STEADY_RECORDS):
            continue
        samples = [(t, b) for t, b in samples if start <= t <= end]
        grew = [t for (t, b), (_, b0) in zip(samples[1:], samples[:-1], strict=True) if b > b0]
        gaps = np.diff(grew) if len(grew) > 1 else np.array([])
        out[name] = {"growths": len(grew), "max_gap_s": float(gaps.max()) if gaps.size
                     else None}
    limit = FLUSH_LIMIT_S + max(stall_s, writer_stall_s, poller_stall)
    ok = bool(out) and all(v["growths"] >= 2 and (v["max_gap_s"] or 0) <= limit
                           for v in out.values())
    return {"files": out, "limit_s": limit, "flush_limit_s": FLUSH_LIMIT_S,
            "plant_stall_s": stall_s, "writer_stall_s": writer_stall_s,
            "poller_stall_s": poller_stall, "ok": ok}


def record_counts(plant_dirs: list[Path], fc_dirs: list[Path]) -> dict:
    checks = []

    def check(what: str, status: dict, recorded: int, expected: int | None,
              step: bool = False) -> None:
        final = bool(status.get("final"))
        ok = recorded == expected
        # a node ended by an error (a lost CAN hub) during step k: k is in its status, the
        # step's row may not have been written
        broken = step and status.get("verdict") in NODE_BROKE
        if broken and expected is not None:
            ok = recorded in (expected - 1, expected)
        checks.append({"what": what, "recorded": recorded, "expected": expected,
                       "final": final, "ok": ok if final else None,
                       **({"note": f"ended {status['verdict']} during its last step"}
                          if broken else {})})

    def label(d: Path, first: Path) -> str:
        return "" if d == first else f" ({d.name})"

    for d in plant_dirs:
        status = status_of(d / "plant_status.json")
        check(f"truth rows = plant steps{label(d, plant_dirs[0])}", status,
              count_rows(d / "truth.csv"), status.get("k", -1) + 1, step=True)
        check(f"plant{label(d, plant_dirs[0])}: bus log frames = frames sent", status,
              len(read_candump(d / "bus_plant.log", rx=False)),
              sum((status.get("sent") or {}).values()))
    for d in fc_dirs:
        status = status_of(d / "fc_status.json")
        check(f"FC rows = samples{label(d, fc_dirs[0])}", status, count_rows(d / "fc.csv"),
              status.get("k", -1) + 1 - (status.get("skipped_samples") or 0), step=True)
        check(f"flight computer{label(d, fc_dirs[0])}: bus log frames = frames sent", status,
              len(read_candump(d / "bus_fc.log", rx=False)),
              sum((status.get("sent") or {}).values()))
    return {"checks": checks, "ok": all(c["ok"] is not False for c in checks)}


def final_state(plant_dir: Path, summary: dict, cfg, last_s: float = 5.0) -> dict:
    """The loop at the end: bounded (the soak's criterion) and settled (the scenario's bands).

    Bounded: over the last ``last_s`` seconds V and theta stay within
    :data:`BOUNDED_FACTOR` times the settle bands of the set point (a loop that a stall of the
    host or the faults disturb, but that does not run away); settled: within the bands.
    """
    truth = read_tail(plant_dir / "truth.csv", last_s, ("t", "V", "theta"))
    setpoint = (summary.get("response") or {}).get("setpoint")
    if not setpoint or not len(truth.get("t", [])):
        return {"ok": False, "settled": False, "detail": "no truth rows or no set point"}
    bands = cfg.simulation.response
    tail = truth["t"] >= truth["t"][-1] - last_s
    dv = float(np.max(np.abs(truth["V"][tail] - setpoint["V_ft_s"])))
    dth = float(np.max(np.abs(truth["theta"][tail] - setpoint["theta_rad"])))
    band_v, band_th = bands.settle_band_V_ft_s, bands.settle_band_theta_rad
    ok = dv <= BOUNDED_FACTOR * band_v and dth <= BOUNDED_FACTOR * band_th
    return {"ok": ok, "settled": dv <= band_v and dth <= band_th, "last_s": last_s,
            "max_V_error_ft_s": dv, "max_theta_error_rad": dth,
            "detail": f"last {last_s:g} s: |V - Vref| <= {dv:.3f} ft/s, |theta - theta_ref| "
                      f"<= {dth:.4f} rad (bounded: {BOUNDED_FACTOR:g}x the bands "
                      f"{band_v:g} ft/s, {band_th:g} rad)"}
