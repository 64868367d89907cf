"""Shared fixtures: the default config, its parameter vector and trim point."""

from __future__ import annotations

import os

import pytest

from config import load_config
from plant_sim.parameters import parameter_vector
from plant_sim.trim import trim
from tests.reports import REPORTS as _SOAK_REPORTS
from tests.reports import print_reports


def pytest_terminal_summary(terminalreporter) -> None:
    """Print the reports the tests registered (``tests/reports.py``) last: they close the CI log."""
    print_reports(terminalreporter)


def _threads() -> list[int]:
    return [int(tid) for tid in os.listdir("/proc/self/task")]


@pytest.fixture(autouse=True)
def _keep_the_test_process_scheduling():
    """Undo any SCHED_FIFO or CPU pinning a test applied to this process (every thread).

    A node run in-process asks for SCHED_FIFO and an affinity; left in force, the rest of the
    suite (and every process it forks) would run real-time on one CPU, where a spinning
    thread starves the others.
    """
    if not hasattr(os, "sched_getaffinity"):
        yield
        return
    affinity = os.sched_getaffinity(0)
    yield
    for tid in _threads():
        try:
            if os.sched_getscheduler(tid) != os.SCHED_OTHER:
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
            os.sched_setaffinity(tid, affinity)
        except OSError:  # the thread ended meanwhile
            pass


@pytest.fixture(scope="session")
def cfg():
    """The default configuration."""
    return load_config()


@pytest.fixture(scope="session")
def params(cfg):
    """The default aircraft's parameter vector."""
    return parameter_vector(cfg.aircraft)


@pytest.fixture(scope="session")
def nominal_trim(cfg):
    """The nominal trim point."""
    return trim(cfg.aircraft, cfg.flight_condition)


@pytest.fixture(scope="session")
def soak_reports() -> list[tuple[str, str]]:
    """Append ``(test, table)`` here: the tables are printed at the end of the pytest output."""
    return _SOAK_REPORTS
