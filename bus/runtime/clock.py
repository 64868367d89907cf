"""The deadline clock of the rig's nodes: absolute deadlines on the monotonic clock.

Both nodes (plant and flight computer) run loops whose k-th iteration is due at
``start + k * period`` on ``CLOCK_MONOTONIC`` (:func:`time.monotonic_ns`, the clock the
transports stamp frames with).  Deadlines are computed from ``k``, never by adding to the
previous one, so a loop never accumulates drift.  A loop sleeps (or waits on its transport)
until ``spin_s`` before the deadline and then spins on the clock.

Lateness of an iteration is ``start_time - deadline``.  An *overrun* is a deadline that had
already passed when the loop came to wait for it (the previous iteration's work, or a stall,
ran past it).  Deadlines are counted once each, so a step that takes 3 periods (or a 3-period
stall) counts 3, and the fast catch-up iterations after it count nothing more.  What a loop
does after a stall depends on what it is:

* the plant (the physics) catches up -- :meth:`DeadlineClock.wait_until` on every step,
  the missed ones run back to back -- so simulated time stays locked to the wall clock;
* a sampled controller must not replay samples it missed (twenty integrator steps in a few
  milliseconds, on one stale measurement): :meth:`DeadlineClock.wait_skipping` skips every
  deadline that lies a whole period or more in the past, counts each as an overrun, and
  waits for the next deadline still ahead.
"""

from __future__ import annotations

import time
from collections.abc import Callable

NS = 1_000_000_000
"""Nanoseconds per second."""
GIL_SWITCH_INTERVAL_S = 1e-4
"""``sys.setswitchinterval`` of a node's real-time loop: Python's default 5 ms would let the
transport and record threads hold the GIL past a 1 ms deadline."""


class DeadlineClock:
    """Absolute deadlines ``start + k * period`` on the monotonic clock.

    Parameters
    ----------
    period_s : float
        Loop period [s].
    spin_s : float
        Sleep until this long before a deadline, then spin [s].
    start_ns : int, optional
        Deadline of iteration 0 in ``time.monotonic_ns()`` (default: now).
    """

    def __init__(self, period_s: float, spin_s: float = 2e-4, start_ns: int | None = None):
        if period_s <= 0:
            raise ValueError(f"period_s must be > 0, got {period_s}")
        self.period_ns = round(period_s * NS)
        self.spin_ns = round(spin_s * NS)
        self.start_ns = time.monotonic_ns() if start_ns is None else int(start_ns)
        self.missed = False

    @property
    def period_s(self) -> float:
        """The loop period [s]."""
        return self.period_ns / NS

    def deadline_ns(self, k: int) -> int:
        """Deadline of iteration ``k`` [ns of ``time.monotonic_ns``]."""
        return self.start_ns + k * self.period_ns

    def wait_until(
        self, deadline_ns: int, idle: Callable[[float], object] | None = None
    ) -> int:
        """Wait for ``deadline_ns``; return the lateness [ns] at return (>= 0).

        Sets :attr:`missed` when the deadline had already passed on entry (the previous
        iteration's work, or a stall, ran past it): one overrun.

        Parameters
        ----------
        deadline_ns : int
            Absolute deadline (``time.monotonic_ns``).
        idle : callable (timeout_s) -> object, optional
            Called repeatedly while more than ``spin_s`` remains, with the time left before
            the spin phase; it may return early (e.g. a transport's ``recv`` that wakes on a
            frame).  Default: :func:`time.sleep`.
        """
        sleep = idle if idle is not None else time.sleep
        self.missed = time.monotonic_ns() > deadline_ns
        while True:
            remaining = deadline_ns - self.spin_ns - time.monotonic_ns()
            if remaining <= 0:
                break
            sleep(remaining / NS)
        while True:
            now = time.monotonic_ns()
            if now >= deadline_ns:
                return now - deadline_ns

    def wait_skipping(
        self, k: int, idle: Callable[[float], object] | None = None, last_k: int | None = None
    ) -> tuple[int, int, int]:
        """Wait for iteration ``k``, skipping the deadlines that already lie a period behind.

        A real-time sampler does not replay what a stall made it miss.  If, on entry or on
        waking up (a stall may also hit inside the wait), the deadline of ``k`` is a whole
        period or more in the past, every deadline that passed is skipped and the loop waits
        for the first one still ahead; a deadline missed by less than a period is run late,
        in its own period (flagged in :attr:`missed`, as :meth:`wait_until` does).

        Parameters
        ----------
        k : int
            The iteration the loop would run next.
        idle : callable, optional
            As for :meth:`wait_until`.
        last_k : int, optional
            The loop's last iteration: never skipped (run late if its deadline passed).

        Returns
        -------
        k_run : int
            The iteration to run now (``k`` plus the skipped ones).
        lateness_ns : int
            Lateness of ``k_run`` at return (>= 0).
        skipped : int
            Deadlines skipped (``k_run - k``), each a missed deadline.
        """
        first = k
        while True:
            behind = time.monotonic_ns() - self.deadline_ns(k)
            if behind >= self.period_ns:
                ahead = behind // self.period_ns + 1  # deadline(k + ahead) lies ahead
                if last_k is not None:
                    ahead = max(0, min(ahead, last_k - k))
                k += ahead
            lateness = self.wait_until(self.deadline_ns(k), idle)
            if lateness < self.period_ns or (last_k is not None and k >= last_k):
                return k, lateness, k - first


def sleeping(drain: Callable[[], object]) -> Callable[[float], None]:
    """An ``idle`` for :meth:`DeadlineClock.wait_until` that sleeps the whole wait at once.

    Each call runs ``drain()`` (take every frame already received, without waiting), then
    sleeps the full ``timeout``: one wake-up per period, as the bare loop of the host's floor
    (:mod:`bus.runtime.host_floor`).  A frame that arrives meanwhile is taken when the loop
    wakes, before its deadline; its reception stamp is that moment.  For a loop that acts on
    frames only at its deadlines (the plant applies controls at step boundaries).
    """

    def idle(timeout: float) -> None:
        drain()
        time.sleep(timeout)

    return idle
