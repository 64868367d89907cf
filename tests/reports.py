"""Reports the tests register, printed at the end of the pytest output (so they close the CI log).

A test that ran a soak or a timed run calls :func:`add` with a title and the text (a soak
table, timing figures) *before* it asserts, so a failing run still shows its figures;
``tests/conftest.py``'s ``pytest_terminal_summary`` calls :func:`print_reports`.
"""

from __future__ import annotations

import json

REPORTS: list[tuple[str, str]] = []
"""(title, text) of every report registered in this pytest process, in order."""
SECTION = "soak reports"


def add(title: str, text: str | dict) -> None:
    """Register a report: ``text`` as is, or a mapping printed as indented JSON."""
    REPORTS.append((title, text if isinstance(text, str) else json.dumps(text, indent=1)))


def print_reports(terminalreporter) -> None:
    """Write every registered report in a section of its own (nothing when there is none)."""
    if not REPORTS:
        return
    terminalreporter.section(SECTION)
    for title, text in REPORTS:
        terminalreporter.write_line(f"--- {title}")
        terminalreporter.write_line(text)
