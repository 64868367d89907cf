"""OS scheduling of a node: ``SCHED_FIFO`` and CPU affinity, with clean fallbacks; the CPUs
and priority of the other threads of a real-time run; the start-up heap frozen before the
clock; the process's memory locked."""

from __future__ import annotations

import ctypes
import gc
import os
import struct
import threading
from collections.abc import Sequence

from bus.runtime.rt_privileges import fifo_refusal_cause


def apply_scheduling(fifo: bool, priority: int, cpus: Sequence[int],
                     all_threads: bool = False, keep_off: Sequence[int] = (),
                     latency_qos: bool = False) -> dict:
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
    keep_off : sequence of int
        Real time: CPUs every *other* thread of the process leaves (the plant's,
        :func:`housekeeping_cpus`); the threads they start later inherit that.
    latency_qos : bool
        Real time: hold every CPU's wake-up latency at 0 (:func:`hold_cpu_latency`).

    Returns
    -------
    dict
        ``policy`` (``"SCHED_FIFO"`` or ``"SCHED_OTHER"``), ``priority``, ``affinity`` (the
        CPUs in force), ``requested``, ``scope`` (``"thread"`` or ``"process"``),
        ``notes`` (why a request was not granted), ``others_cpus`` (the other threads' CPUs
        with ``keep_off``, else ``None``), ``helpers`` (:func:`_raise_helpers`) and
        ``memory_locked`` (real time: :func:`lock_memory`; lockstep: ``None``) and
        ``cpu_latency_held`` (real time with ``latency_qos``: :func:`hold_cpu_latency`;
        else ``None``).
    """
    notes: list[str] = []
    others = None if all_threads else housekeeping_cpus(keep_off)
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
        affinity = sorted(os.sched_getaffinity(0))
        if cpus:
            try:
                # the kernel keeps the wanted CPUs the process may use (its cpuset): the
                # caller's own mask is no limit (the supervisor may have narrowed it)
                os.sched_setaffinity(0, cpus)
                affinity = sorted(os.sched_getaffinity(0))
            except OSError as exc:
                notes.append(f"CPU affinity {list(cpus)} refused ({exc})")
            missing = sorted(set(cpus) - set(affinity))
            if missing:
                notes.append(f"CPUs {missing} not available (have {affinity})")
            if all_threads and set(affinity) <= set(cpus):
                notes += pin_threads(affinity)
    elif cpus:
        notes.append("CPU affinity unavailable on this platform")
    if others is not None:
        notes += pin_threads(others, skip=threading.get_native_id())
    helpers = (_raise_helpers(granted_priority) if policy == "SCHED_FIFO" and not all_threads
               else None)
    locked = None
    latency = None
    if not all_threads:
        locked, note = lock_memory()
        notes += [note] if note else []
        if latency_qos:
            latency, note = hold_cpu_latency()
            notes += [note] if note else []
    return {"policy": policy, "priority": granted_priority, "affinity": affinity,
            "requested": {"fifo": fifo, "priority": priority, "cpus": list(cpus)},
            "scope": "process" if all_threads else "thread", "notes": notes,
            "others_cpus": others, "helpers": helpers, "memory_locked": locked,
            "cpu_latency_held": latency}


MCL_CURRENT, MCL_FUTURE, MCL_ONFAULT = 1, 2, 4
"""``mlockall`` flags (``<sys/mman.h>`` on Linux)."""


def lock_memory() -> tuple[bool, str]:
    """``mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT)``: no page the process touched is
    ever paged out (a major fault inside a deadline), and nothing is populated ahead:
    without ``MCL_ONFAULT`` every reserved mapping (thread stacks, malloc arenas) became
    resident, a node locked 1.5 GB (``VmLck``) with 587 MB resident.

    Returns ``(locked, note)``; the note says why not (``RLIMIT_MEMLOCK``, no ``libc``).
    """
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        failed = libc.mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT) != 0
    except (OSError, AttributeError) as exc:
        return False, f"memory not locked ({exc})"
    if failed:
        err = ctypes.get_errno()
        return False, f"memory not locked (mlockall: {os.strerror(err)}; RLIMIT_MEMLOCK)"
    return True, ""


CPU_LATENCY_QOS = "/dev/cpu_dma_latency"
"""The kernel's CPU wake-up latency request (PM QoS): while a process holds it open with a
value written, no CPU enters an idle state slower to leave than that."""
_held_latency: list[int] = []  # the open request (released when the process exits)


def hold_cpu_latency(max_us: int = 0) -> tuple[bool, str]:
    """Ask that no CPU idles in a state slower than ``max_us`` to leave, for as long as the
    process lives (``cyclictest`` does the same).  At 0 an idle CPU polls instead of
    halting: in a VM a halted virtual CPU waits for the hypervisor to run it again, which
    can wake a sleeping loop milliseconds late (``host_wakeup`` stalls,
    :mod:`bus.runtime.host_floor`).  The price is that idle CPUs keep the host's cores busy.

    Returns ``(held, note)``; the note says why not (no such device, permission).
    """
    if _held_latency:
        return True, ""
    try:
        fd = os.open(CPU_LATENCY_QOS, os.O_WRONLY)
    except OSError as exc:
        return False, f"CPU latency not held ({CPU_LATENCY_QOS}: {exc.strerror})"
    try:
        os.write(fd, struct.pack("i", max_us))
    except OSError as exc:
        os.close(fd)
        return False, f"CPU latency not held (writing {CPU_LATENCY_QOS}: {exc.strerror})"
    _held_latency.append(fd)
    return True, ""


HELPER_PRIORITY = 1
"""``SCHED_FIFO`` priority of a real-time node's other threads (the lowest)."""
TIMING_HELPERS = ("zenoh-recv-waker",)
"""Threads (Python names) that end the timing thread's own waits: they get its priority.
The receive watchdog (:class:`bus.zenoh_transport._Waker`) only sleeps towards a wait's
deadline; at the lowest priority, on a CPU busy with other real-time work, it woke a flight
computer blocked in its receive 100 ms late (two samples skipped)."""


def _raise_helpers(timing_priority: int = HELPER_PRIORITY) -> dict:
    """Give the process's other threads ``SCHED_FIFO`` at :data:`HELPER_PRIORITY`, and those
    of :data:`TIMING_HELPERS` at ``timing_priority`` (the timing thread's).

    The timing thread waits for what they hold: the GIL (the record writer, the bus
    recorder, the receive watchdog) and the subscriber channel's lock (Zenoh's receive
    thread, while it queues a frame).  As ordinary threads on a busy CPU, one preempted
    while holding either kept the timing thread waiting for 0.5-8 ms (traced on a shared VM);
    at the lowest real-time priority only a real-time thread (the flight computer's) can
    preempt them.
    """
    try:
        tids = [int(name) for name in os.listdir("/proc/self/task")]
    except OSError as exc:
        return {"policy": None, "notes": [f"other threads not raised ({exc})"]}
    me = threading.get_native_id()
    timing = {t.native_id for t in threading.enumerate() if t.name in TIMING_HELPERS}
    raised, refused = 0, []
    for tid in tids:
        if tid == me:
            continue
        priority = timing_priority if tid in timing else HELPER_PRIORITY
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
            raised += 1
        except OSError:  # ended meanwhile, or refused
            refused.append(tid)
    return {"policy": "SCHED_FIFO", "priority": HELPER_PRIORITY, "threads": raised,
            "refused": refused, "timing_helpers": len(timing & set(tids)),
            "timing_priority": timing_priority}


def pin_threads(cpus: Sequence[int], pid: int | None = None, skip: int | None = None
                ) -> list[str]:
    """Give ``cpus`` to every thread of process ``pid`` (default: this one) but ``skip``
    (a thread id); notes on what could not be done."""
    try:
        tids = [int(name) for name in os.listdir(f"/proc/{pid or 'self'}/task")]
    except OSError as exc:
        return [f"threads not pinned ({exc})"]
    refused = []
    for tid in tids:
        if tid == skip:
            continue
        try:
            os.sched_setaffinity(tid, cpus)
        except OSError:  # a thread that ended meanwhile, or a refusal
            refused.append(tid)
    return [f"threads {refused} not pinned"] if refused else []


def housekeeping_cpus(realtime_cpus: Sequence[int]) -> list[int] | None:
    """The CPUs for everything of a real-time run but the plant's timing thread.

    Every available CPU except ``realtime_cpus`` (the plant's, ``rig.scheduling.plant_cpus``);
    ``None`` when there is nothing to keep apart (no affinity support, no real-time CPU
    among the available ones, or no CPU left over).
    """
    if not hasattr(os, "sched_getaffinity") or not realtime_cpus:
        return None
    available = sorted(os.sched_getaffinity(0))
    rest = [c for c in available if c not in set(realtime_cpus)]
    return rest if rest and len(rest) < len(available) else None


def leave_realtime_cpus(realtime_cpus: Sequence[int]) -> list[int] | None:
    """Move the calling thread to :func:`housekeeping_cpus` (``None``: left as it was).

    The supervisor's thread, while the nodes run: nothing of a real-time run but the
    plant's timing thread runs on the plant's CPU, where a thread in a system call (this
    kernel does not preempt one, ``PREEMPT_NONE``) or holding the GIL delays the plant's
    wake-up.  The nodes move their own other threads (:func:`apply_scheduling`).
    """
    cpus = housekeeping_cpus(realtime_cpus)
    if cpus is None:
        return None
    try:
        os.sched_setaffinity(0, cpus)
    except OSError:
        return None
    return cpus


def freeze_heap() -> int:
    """Collect garbage once and move every object alive to the permanent generation.

    Call it when a node's start-up objects exist (modules, config, model, transport) and
    before its clock starts: a full collection then walks only what the loop allocated
    since, not the ~140 000 start-up objects (a 53 ms pause in a plant step was measured
    without it); the young collections stay as they are.  Returns the objects frozen.
    """
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()


def lockstep_scheduling(cpus: Sequence[int]) -> dict:
    """Lockstep: no SCHED_FIFO (there is no deadline); the whole process, transport threads
    included, on the node's CPUs (:func:`apply_scheduling`)."""
    report = apply_scheduling(False, 1, cpus, all_threads=True)
    report["notes"].insert(0, "lockstep: SCHED_FIFO not requested")
    return report

