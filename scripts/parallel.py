"""Process pools for the parallel sweeps (sample time, envelope).

Workers come from a *forkserver*, not a fork of the caller: the caller may hold threads (Zenoh
sessions, BLAS thread pools, a test runner's), and a forked copy of a threaded process can
spin or deadlock on a lock whose owner did not come along.  A forkserver forks from a clean,
single-threaded server, so each worker starts from a known state.
"""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor


def process_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` (at least one) processes started by a forkserver."""
    return ProcessPoolExecutor(
        max_workers=max(1, int(workers)), mp_context=multiprocessing.get_context("forkserver")
    )
