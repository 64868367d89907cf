"""A campaign's table: one CSV row per run (``table.csv``), written exactly and read back."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

from scripts.campaign.campaign_plan import FIGURES, Plan, theta_column


def table_columns(plan: Plan, probe_times_s: Sequence[float]) -> list[str]:
    """The table's columns: run, inputs, noise seed, figures, theta at the probe times,
    reason."""
    thetas = [theta_column(t) for t in probe_times_s]
    return ["run", *plan.names, "noise_seed", *FIGURES, *thetas, "reason"]


def write_table(path: Path, rows: list[dict], columns: list[str]) -> Path:
    """All runs as CSV, one row per run (floats written exactly, ``repr``)."""
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns, lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({c: row[c] for c in columns})
    return path


def read_table(path: Path) -> list[dict]:
    """A table written by :func:`write_table`, numbers parsed back to floats."""
    with open(path, newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    for row in rows:
        for key, value in row.items():
            if key not in ("verdict", "reason"):
                row[key] = float(value)
    return rows
