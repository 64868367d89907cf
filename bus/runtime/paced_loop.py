"""Every node's real-time loop: absolute deadlines, the start handshake, the hooks of a tick.

:class:`PacedLoop` is the part of :class:`bus.runtime.node_base.NodeBase` that paces a node.
:meth:`PacedLoop.run_paced` waits for the node's start (:meth:`PacedLoop.await_start`, the
handshake that gives the deadline of tick 0), then per tick ``k``:

1. waits for deadline ``k`` (:class:`~bus.runtime.clock.DeadlineClock`; with
   ``skip_missed`` the deadlines a whole period behind are skipped, as a sampler must, and
   each counts as a missed one), taking frames as they come (:meth:`NodeBase.idle`);
2. names a stall that came before it (:meth:`NodeBase.iteration`), counts its lateness
   and missed deadlines (:attr:`NodeBase.lateness`), and takes the waiting frames;
3. calls :meth:`PacedLoop.on_tick` with the :class:`Tick` -- the node's own work, which may
   wait within the period (:meth:`PacedLoop.wait_until`, the computation delay) or end the
   run (:class:`~bus.runtime.run_end.RunFinished`);
4. writes the status every ``rig.status_period_s`` (and after skipped deadlines), ends the
   run on a stop signal, or ``completed`` after ``last_k``;
5. calls :meth:`PacedLoop.after_tick` (the plant integrates its step there).

The plant, the flight computer, the telemetry bridge and the dashboard all run it.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

from bus.runtime.clock import NS, DeadlineClock
from bus.runtime.run_end import RunFinished
from bus.runtime.stats import LatenessStats
from config.verdicts import Verdict

if TYPE_CHECKING:
    from bus.transport import Transport


class Tick:
    """One tick of :meth:`PacedLoop.run_paced` (one object, updated in place each tick).

    Attributes
    ----------
    k : int
        The tick's index (its deadline is ``start + k * period``).
    deadline_ns : int
        Its deadline (``time.monotonic_ns``).
    late_ns : int
        How late it started [ns] (>= 0).
    skipped : int
        Deadlines skipped just before it (``skip_missed``; else 0).
    missed : int
        Deadlines missed before it ran: the skipped ones, plus its own if it started late
        (tick 0 is due at the start, never late).
    """

    __slots__ = ("k", "deadline_ns", "late_ns", "skipped", "missed")

    def __init__(self) -> None:
        self.k = self.deadline_ns = self.late_ns = self.skipped = self.missed = 0

    @property
    def late_s(self) -> float:
        """Lateness [s]."""
        return self.late_ns / NS

    @property
    def start_s(self) -> float:
        """When the tick started (``time.monotonic``) [s]."""
        return (self.deadline_ns + self.late_ns) / NS


class PacedLoop:
    """The deadline loop of a node (mixed into :class:`~bus.runtime.node_base.NodeBase`)."""

    _loop_clock: DeadlineClock | None = None
    _loop_idle = None
    status_every = 1
    """Ticks between two status files (set by :meth:`run_paced`)."""

    def await_start(self, transport: Transport) -> int | None:
        """The start handshake: block until the run starts and return the deadline of tick 0
        (``time.monotonic_ns``; default ``None``: now)."""
        return None

    def on_tick(self, transport: Transport, tick: Tick) -> None:
        """One tick's work (default: nothing)."""

    def after_tick(self, transport: Transport, tick: Tick) -> None:
        """After the tick's status and stop check (default: nothing)."""

    def wait_until(self, deadline_ns: int) -> int:
        """Within a tick: wait for ``deadline_ns`` taking frames as they come; the lateness
        [ns] (the computation delay of a sample)."""
        return self._loop_clock.wait_until(deadline_ns, self._loop_idle)

    def run_paced(self, transport: Transport, period_s: float,
                  duration_s: float | None = None, *, wait: str = "event",
                  last_k: int | None = None, skip_missed: bool = False,
                  end_reason: str | None = None,
                  switch_interval_s: float | None = None) -> None:
        """Run ticks every ``period_s`` on absolute deadlines until the run ends (module).

        Parameters
        ----------
        duration_s : float, optional
            End ``completed`` after the tick at ``duration_s`` (or at ``last_k``).
        wait : str
            How the loop waits (:meth:`NodeBase.idle`: ``"event"`` or ``"sleep"``).
        skip_missed : bool
            Skip the deadlines a whole period behind (never ``last_k``'s): a sampler.
        end_reason : str, optional
            The reason of the ``completed`` end.
        switch_interval_s : float, optional
            ``sys.setswitchinterval`` once started (a node's real-time loop).

        Raises
        ------
        RunFinished
            Always: the run's end (a stop signal, the last tick, or the node's own).
        """
        self.period_s = period_s
        if self.lateness is None:
            self.lateness = LatenessStats(period_s)
        if last_k is None and duration_s is not None:
            last_k = round(duration_s / period_s)
        if end_reason is None:
            end_reason = f"duration {duration_s} s reached"
        start_ns = self.await_start(transport)
        if switch_interval_s is not None:
            sys.setswitchinterval(switch_interval_s)
        clock = self._loop_clock = DeadlineClock(period_s, self.cfg.rig.scheduling.spin_s,
                                                 start_ns=start_ns)
        idle = self._loop_idle = self.idle(transport, wait)
        status_every = self.status_every = max(1, round(self.cfg.rig.status_period_s / period_s))
        self.watch_stalls(period_s)
        lateness, stop, tick = self.lateness, self.stop, Tick()
        k = self.k
        while True:
            if skip_missed:
                k, late_ns, skipped = clock.wait_skipping(k, idle, last_k)
            else:
                late_ns, skipped = clock.wait_until(clock.deadline_ns(k), idle), 0
            deadline = clock.deadline_ns(k)
            self.k = tick.k = k
            host_stall = self.iteration(deadline + late_ns)
            missed = skipped + int(clock.missed and k > 0)
            lateness.add(late_ns / NS, missed, host_stall)
            tick.deadline_ns, tick.late_ns, tick.skipped, tick.missed = \
                deadline, late_ns, skipped, missed
            self.drain(transport)
            self.on_tick(transport, tick)
            if k % status_every == 0 or skipped:
                self.write_status()
            if stop.is_set():
                raise self.stopped()
            if last_k is not None and k >= last_k:
                raise RunFinished(Verdict.COMPLETED, end_reason)
            self.after_tick(transport, tick)
            k = self.k = self.k + 1
