"""The verdicts of a response, a node and a run, and the exit code of each (defined once).

A run that reached its end has its response's verdict (:data:`RESPONSE`) and exits 0.  One
that did not, or whose bus was flooded or intruded, exits non-zero:

=============  =========  ==============================================================
verdict        exit code  meaning
=============  =========  ==============================================================
stable         0          the response settled in its bands
oscillatory    0          tracked errors still outside their bands at the end
saturated      0          controls saturated beyond their allowed share of the run
diverged       0          the state left ``simulation.divergence`` or the model's domain
completed      0          a node reached its end (its duration, the peer's stop)
stopped        0          a node stopped by a signal from its supervisor
interrupted    3          the run was stopped before its end (a signal, an early stop)
aborted        1          a node gave up (watchdog, silent or missing peer) or was killed
error          1          a node ended on a :class:`~config.errors.HilrigError`
failed         1          a part broke (any other exception, a dead hub, a full disk)
flooded        1          frames beyond their schedule's budget reached a node
intruded       1          frames of a type only that node sends reached it
=============  =========  ==============================================================

:data:`EXIT_REFUSED` (2) stays for refused arguments and configurations.  This module sits
in ``config`` so that the config schemas, the node runtime and the run engines all import it
(``tests/test_layers.py``).
"""

from __future__ import annotations

from enum import StrEnum


class Verdict(StrEnum):
    """One verdict; compares equal to its string (``Verdict.STABLE == "stable"``)."""

    STABLE = "stable"
    OSCILLATORY = "oscillatory"
    SATURATED = "saturated"
    DIVERGED = "diverged"
    COMPLETED = "completed"
    STOPPED = "stopped"
    INTERRUPTED = "interrupted"
    ABORTED = "aborted"
    ERROR = "error"
    FAILED = "failed"
    FLOODED = "flooded"
    INTRUDED = "intruded"

    @property
    def exit_code(self) -> int:
        """The exit code of a process or command whose run ended with this verdict."""
        return EXIT_CODES.get(self, 0)


EXIT_CODES = {
    Verdict.INTERRUPTED: 3,
    Verdict.ABORTED: 1,
    Verdict.ERROR: 1,
    Verdict.FAILED: 1,
    Verdict.FLOODED: 1,
    Verdict.INTRUDED: 1,
}
"""Exit code per verdict that is not 0 (the module's table)."""
EXIT_REFUSED = 2
"""Exit code of refused arguments or a refused configuration (nothing ran)."""

RESPONSE = (Verdict.STABLE, Verdict.OSCILLATORY, Verdict.SATURATED, Verdict.DIVERGED)
"""The verdicts of a closed-loop response (what a scenario may expect)."""
NODE_BROKE = frozenset({Verdict.ERROR, Verdict.FAILED})
"""Node verdicts of a node that broke (an exception ended it, not its own decision)."""
ENDED_EARLY = frozenset({Verdict.INTERRUPTED, Verdict.ABORTED, *NODE_BROKE})
"""Verdicts of a run (or node) that did not reach its end: no response to judge."""
ENDS_THE_RUN = frozenset({Verdict.DIVERGED, Verdict.ABORTED, *NODE_BROKE})
"""Node verdicts that end the whole run and become its verdict."""


def exit_code(verdict: str | None) -> int:
    """The exit code of ``verdict`` (:data:`EXIT_CODES`; 0 for any other string or ``None``)."""
    return EXIT_CODES.get(verdict, 0)
