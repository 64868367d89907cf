"""Real-time clock of the rig's nodes: absolute deadlines, lateness statistics, scheduling.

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

Nothing here imports ``plant_sim`` or ``flight_computer``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import numpy as np

from bus.rt_privileges import fifo_refusal_cause
from bus.runtime.arguments import add_node_arguments, load_node_arguments
from config.errors import HilrigError

NS = 1_000_000_000
"""Nanoseconds per second."""
GIL_SWITCH_INTERVAL_S = 1e-4
"""``sys.setswitchinterval`` of a node's real-time loop: Python's default 5 ms would let the
transport and record threads hold the GIL past a 1 ms deadline."""


def monotonic_s() -> float:
    """``CLOCK_MONOTONIC`` in seconds (the transports' timestamps use the same clock)."""
    return time.monotonic_ns() / NS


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


def polling(drain: Callable[[], object], poll_s: float) -> Callable[[float], None]:
    """An ``idle`` for :meth:`DeadlineClock.wait_until` that polls instead of blocking.

    Each call runs ``drain()`` (e.g. take every frame already received, without waiting),
    then sleeps ``min(timeout, poll_s)``.  The wake-up precision is then that of
    :func:`time.sleep`, independent of how a transport implements a receive timeout, and
    frames are picked up at most ``poll_s`` after their arrival.
    """

    def idle(timeout: float) -> None:
        drain()
        time.sleep(min(timeout, poll_s))

    return idle


def overruns_of(lateness_s: np.ndarray, period_s: float, missed=None) -> int:
    """Missed deadlines: the ``missed`` flags if recorded, else iterations late by >= a period.

    The fallback (no flags) undercounts a stall of ``m`` periods by about one.
    """
    if missed is not None:
        return int(np.asarray(missed, dtype=float)[np.isfinite(lateness_s)].sum())
    return int((np.asarray(lateness_s, dtype=float) >= period_s).sum())


def distribution(values: Iterable[float] | np.ndarray) -> dict[str, float | int | None]:
    """``count``, ``p50_s``, ``p99_s``, ``p999_s``, ``max_s``, ``mean_s`` of a sample [s].

    Empty samples give ``count = 0`` and ``None`` figures.
    """
    array = np.asarray(list(values) if not isinstance(values, np.ndarray) else values, float)
    array = array[np.isfinite(array)]
    if array.size == 0:
        return {"count": 0, "p50_s": None, "p99_s": None, "p999_s": None, "max_s": None,
                "mean_s": None}
    p50, p99, p999 = np.percentile(array, [50.0, 99.0, 99.9])
    return {"count": int(array.size), "p50_s": float(p50), "p99_s": float(p99),
            "p999_s": float(p999), "max_s": float(array.max()), "mean_s": float(array.mean())}


def lateness_summary(
    lateness_s: np.ndarray | Sequence[float], period_s: float, missed=None
) -> dict:
    """Timing figures of a deadline loop from the lateness of each iteration [s].

    Parameters
    ----------
    lateness_s : array (N,)
        Lateness of each iteration [s] (NaN entries are ignored).
    period_s : float
    missed : array (N,) of bool, optional
        Per iteration: its deadline had passed before the loop waited (see the module).

    Returns
    -------
    dict
        :func:`distribution` figures plus ``period_s``, ``overruns`` (missed deadlines),
        ``overrun_fraction`` (per iteration) and ``late_steps`` (iterations late by a
        period or more).
    """
    raw = np.asarray(lateness_s, dtype=float)
    overruns = overruns_of(raw, period_s, missed)
    array = raw[np.isfinite(raw)]
    figures = distribution(array)
    figures.update(
        period_s=period_s,
        overruns=overruns,
        overrun_fraction=(overruns / array.size) if array.size else None,
        late_steps=int((array >= period_s).sum()),
    )
    return figures


class LatenessStats:
    """Running lateness figures of one loop (cheap to update, summarized on demand).

    Parameters
    ----------
    period_s : float
    """

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self._values: list[float] = []
        self._missed: list[bool] = []
        self.overruns = 0
        self.max_s = 0.0

    def add(self, lateness_s: float, missed: bool | int) -> None:
        """Record one iteration's lateness [s] and the deadlines it missed (a flag, or a
        count when skipped deadlines are attributed to it: :meth:`DeadlineClock.wait_skipping`)."""
        self._values.append(lateness_s)
        self._missed.append(missed)
        self.overruns += missed
        if lateness_s > self.max_s:
            self.max_s = lateness_s

    @property
    def count(self) -> int:
        """Iterations recorded."""
        return len(self._values)

    def summary(self) -> dict:
        """:func:`lateness_summary` of everything recorded."""
        return lateness_summary(np.asarray(self._values), self.period_s,
                                np.asarray(self._missed))


def apply_scheduling(fifo: bool, priority: int, cpus: Sequence[int],
                     all_threads: bool = False) -> dict:
    """Ask for ``SCHED_FIFO`` and CPU affinity for the calling thread; fall back cleanly.

    Parameters
    ----------
    fifo : bool
        Request ``SCHED_FIFO`` at ``priority``.
    priority : int
    cpus : sequence of int
        Wanted CPUs (empty: leave the affinity alone).  CPUs this machine lacks are dropped.
    all_threads : bool
        Give the affinity to every thread of the process (Linux ``/proc/self/task``), not
        only the caller: lockstep pins the whole node, its transport's threads included, so
        a frame's hand-over between them never needs a wake-up on the other CPU.

    Returns
    -------
    dict
        ``policy`` (``"SCHED_FIFO"`` or ``"SCHED_OTHER"``), ``priority``, ``affinity`` (the
        CPUs in force), ``requested``, ``scope`` (``"thread"`` or ``"process"``) and
        ``notes`` (why a request was not granted).
    """
    notes: list[str] = []
    policy = "SCHED_OTHER"
    granted_priority = 0
    if fifo:
        if not hasattr(os, "sched_setscheduler"):
            notes.append("SCHED_FIFO unavailable on this platform")
        else:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
                policy, granted_priority = "SCHED_FIFO", priority
            except (PermissionError, OSError) as exc:
                notes.append(f"SCHED_FIFO refused ({exc}; {fifo_refusal_cause(priority)}); "
                             "running SCHED_OTHER")
    affinity: list[int] | None = None
    if hasattr(os, "sched_getaffinity"):
        available = sorted(os.sched_getaffinity(0))
        affinity = available
        wanted = [c for c in cpus if c in available]
        if cpus and len(wanted) < len(cpus):
            notes.append(f"CPUs {sorted(set(cpus) - set(available))} not available "
                         f"(have {available})")
        if wanted:
            try:
                os.sched_setaffinity(0, wanted)
                affinity = sorted(os.sched_getaffinity(0))
            except OSError as exc:
                notes.append(f"CPU affinity {wanted} refused ({exc})")
            if all_threads and affinity == sorted(wanted):
                notes += _pin_other_threads(wanted)
    elif cpus:
        notes.append("CPU affinity unavailable on this platform")
    return {"policy": policy, "priority": granted_priority, "affinity": affinity,
            "requested": {"fifo": fifo, "priority": priority, "cpus": list(cpus)},
            "scope": "process" if all_threads else "thread", "notes": notes}


def _pin_other_threads(cpus: Sequence[int]) -> list[str]:
    """Give ``cpus`` to every thread of this process; notes on what could not be done."""
    try:
        tids = [int(name) for name in os.listdir("/proc/self/task")]
    except OSError as exc:
        return [f"other threads not pinned ({exc})"]
    refused = []
    for tid in tids:
        try:
            os.sched_setaffinity(tid, cpus)
        except OSError:  # a thread that ended meanwhile, or a refusal
            refused.append(tid)
    return [f"threads {refused} not pinned"] if refused else []


def stop_on_signals(
    signals: Sequence[int] = (signal.SIGTERM, signal.SIGINT),
) -> threading.Event:
    """An event set by SIGTERM or SIGINT (call from the main thread); remembers the signal.

    The returned event has an attribute ``signal_name`` (``None`` until a signal came).
    """
    event = threading.Event()
    event.signal_name = None  # type: ignore[attr-defined]

    def handler(signum, _frame):
        event.signal_name = signal.Signals(signum).name  # type: ignore[attr-defined]
        event.set()

    for signum in signals:
        signal.signal(signum, handler)
    return event


class BackgroundWriter:
    """A thread that runs record writes (CSV rows, status files) off a timing loop.

    Blocking calls (``fsync``, file replacement) then never delay a deadline.  Work items
    run in submission order; :meth:`close` runs what is queued and stops the thread.

    Parameters
    ----------
    threaded : bool
        ``False`` runs each item at once in the caller (lockstep: no deadline to protect,
        and no GIL hand-over between two busy threads on every frame).
    """

    def __init__(self, threaded: bool = True) -> None:
        import queue

        self.threaded = threaded
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._loop, name="record-writer", daemon=True)
        if threaded:
            self._thread.start()

    def submit(self, fn: Callable, *args) -> None:
        """Queue ``fn(*args)`` (or run it now when not threaded)."""
        if self.threaded:
            self._queue.put((fn, args))
        else:
            fn(*args)

    def _loop(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            fn, args = item
            try:
                fn(*args)
            except Exception as exc:  # a record write must not kill the node silently
                import sys

                print(f"record writer: {fn!r} failed: {exc}", file=sys.stderr)

    def close(self) -> None:
        """Finish the queued work and stop (idempotent)."""
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join(timeout=10.0)


def write_json_atomic(path: str | os.PathLike, obj: object) -> None:
    """Write ``obj`` as JSON to ``path`` through a temporary file and a rename.

    A reader (the runner's status line) never sees half a file, and a crash leaves the
    previous complete version.
    """
    target = Path(path)
    tmp = target.with_name(target.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=1, default=_jsonable) + "\n")
    os.replace(tmp, target)


def _jsonable(obj: object) -> object:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, frozenset | set):
        return sorted(obj)
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


class RunFinished(Exception):
    """Ends a node's run from inside a step, with its verdict (divergence, watchdog stop...)."""

    def __init__(self, verdict: str, reason: str) -> None:
        super().__init__(reason)
        self.verdict, self.reason = verdict, reason


FAILING_VERDICTS = ("error", "failed")
"""Node verdicts of a run that broke: ``error`` (a :class:`~config.errors.HilrigError`: the
project refused or lost something and said why), ``failed`` (any other exception)."""


def failure_cause(exc: BaseException) -> str:
    """One line naming an exception that is not the project's own: ``Type: message``, and
    the exception it was raised while handling, if any (often the first failure)."""

    def name(error: BaseException) -> str:
        text = " ".join(str(error).split())
        return f"{type(error).__name__}: {text}" if text else type(error).__name__

    context = exc.__cause__ or (None if exc.__suppress_context__ else exc.__context__)
    return name(exc) + (f" (while handling {name(context)})" if context is not None else "")


def node_outcome(exc: BaseException) -> tuple[str, str]:
    """A node's ``(verdict, reason)`` for the exception that ended its run.

    :class:`RunFinished` carries its own; a :class:`~config.errors.PeerSilentError` is
    ``aborted``; another :class:`~config.errors.HilrigError` is ``error``; anything else is
    ``failed`` with :func:`failure_cause` (its traceback goes to stderr), never
    ``completed``.
    """
    from bus.errors import PeerSilentError

    if isinstance(exc, RunFinished):
        return exc.verdict, exc.reason
    if isinstance(exc, PeerSilentError):
        return "aborted", str(exc)
    if isinstance(exc, HilrigError):
        return "error", str(exc)
    import traceback

    traceback.print_exception(exc, file=sys.stderr)
    return "failed", failure_cause(exc)


def lockstep_scheduling(cpus: Sequence[int]) -> dict:
    """Lockstep: no SCHED_FIFO (there is no deadline); the whole process, transport threads
    included, on the node's CPUs (:func:`apply_scheduling`)."""
    report = apply_scheduling(False, 1, cpus, all_threads=True)
    report["notes"].insert(0, "lockstep: SCHED_FIFO not requested")
    return report


def node_main(prog: str, description: str, make_node: Callable, argv: list[str] | None,
              add_arguments: Callable | None = None) -> int:
    """The shared ``main`` of ``python -m plant_sim`` and ``python -m flight_computer``.

    Parses the node arguments (``config.rig_schema.add_node_arguments`` plus
    ``add_arguments(parser)``), builds the node with ``make_node(args, cfg, scenario,
    duration_s, stop)``, runs it, prints its final report as one JSON line and returns 0 (or
    1 for a :data:`FAILING_VERDICTS` verdict, 2 for a refused configuration).
    """
    parser = argparse.ArgumentParser(prog=f"python -m {prog}", description=description,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_node_arguments(parser)
    if add_arguments is not None:
        add_arguments(parser)
    args = parser.parse_args(argv)
    stop = stop_on_signals()
    try:
        cfg, scenario, duration = load_node_arguments(args)
        node = make_node(args, cfg, scenario, duration, stop)
    except HilrigError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    report = node.run(lockstep=args.lockstep)
    print(json.dumps({k: report[k] for k in ("role", "verdict", "reason", "t", "k")}))
    return 1 if report["verdict"] in FAILING_VERDICTS else 0
