"""OS scheduling of a node: ``SCHED_FIFO`` and CPU affinity, with clean fallbacks."""

from __future__ import annotations

import os
from collections.abc import Sequence

from bus.runtime.rt_privileges import fifo_refusal_cause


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


def lockstep_scheduling(cpus: Sequence[int]) -> dict:
    """Lockstep: no SCHED_FIFO (there is no deadline); the whole process, transport threads
    included, on the node's CPUs (:func:`apply_scheduling`)."""
    report = apply_scheduling(False, 1, cpus, all_threads=True)
    report["notes"].insert(0, "lockstep: SCHED_FIFO not requested")
    return report

