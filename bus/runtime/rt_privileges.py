"""Why the kernel refused ``SCHED_FIFO``: the privilege this process lacks.

Three things decide it on Linux (see sched(7)): the capability ``CAP_SYS_NICE``, or else a
soft ``RLIMIT_RTPRIO`` at least as high as the priority asked; and, on kernels with real-time
group scheduling (cgroup v1 ``cpu.rt_runtime_us``), some real-time CPU time for the cgroup
the process is in.  A container gets the first with ``cap_add: SYS_NICE``, the second with
``ulimits: rtprio`` and the third with ``cpu_rt_runtime`` (README, "Containers").
"""

from __future__ import annotations

import resource
from pathlib import Path

CAP_SYS_NICE = 23
"""Bit of ``CAP_SYS_NICE`` in the capability masks of ``/proc/<pid>/status``."""


def has_capability(bit: int, status: str | None = None) -> bool | None:
    """Whether the effective capability set holds ``bit`` (``None``: cannot tell).

    ``status`` is the text of ``/proc/self/status`` (read when not given).
    """
    try:
        text = status if status is not None else Path("/proc/self/status").read_text()
    except OSError:
        return None
    for line in text.splitlines():
        if line.startswith("CapEff:"):
            return bool(int(line.split()[1], 16) >> bit & 1)
    return None


def cgroup_rt_runtime_us(proc_cgroup: str | None = None,
                         root: Path = Path("/sys/fs/cgroup")) -> int | None:
    """``cpu.rt_runtime_us`` of this process's cgroup (``None``: no real-time group scheduling).

    Looks in the cgroup v1 ``cpu`` hierarchy at the path ``/proc/self/cgroup`` names, then at
    the hierarchy's root (a container sees its own cgroup mounted there).
    """
    try:
        text = proc_cgroup if proc_cgroup is not None else Path("/proc/self/cgroup").read_text()
    except OSError:
        return None
    for line in text.splitlines():
        _, _, rest = line.partition(":")
        controllers, _, path = rest.partition(":")
        if "cpu" not in controllers.split(","):
            continue
        for mount in (root / controllers, root / "cpu", root / "cpu,cpuacct"):
            for folder in (mount / path.lstrip("/"), mount):
                try:
                    return int((folder / "cpu.rt_runtime_us").read_text())
                except (OSError, ValueError):
                    continue
    return None


def fifo_refusal_cause(priority: int) -> str:
    """What this process lacks for ``SCHED_FIFO`` at ``priority``, in words.

    Examples: ``"lacks CAP_SYS_NICE (or RLIMIT_RTPRIO >= 50; soft limit 0)"``,
    ``"lacks real-time CPU time in its cgroup (cpu.rt_runtime_us = 0)"``.
    """
    lacks = []
    soft, _hard = resource.getrlimit(resource.RLIMIT_RTPRIO)
    capable = has_capability(CAP_SYS_NICE)  # None (unknown) counts as lacking
    if not capable and soft != resource.RLIM_INFINITY and soft < priority:
        lacks.append(f"CAP_SYS_NICE (or RLIMIT_RTPRIO >= {priority}; soft limit {soft})")
    if cgroup_rt_runtime_us() == 0:
        lacks.append("real-time CPU time in its cgroup (cpu.rt_runtime_us = 0)")
    if not lacks:
        return "no missing privilege found (CAP_SYS_NICE or RLIMIT_RTPRIO and cgroup "\
               "real-time time look granted)"
    return "lacks " + " and ".join(lacks)
