"""The end of a node's run: :class:`RunFinished` and the verdict of any exception."""

from __future__ import annotations

import sys

from config.errors import Diverged, HilrigError
from config.verdicts import Verdict


class RunFinished(Exception):
    """Ends a node's run from inside a step, with its verdict (divergence, watchdog stop...)."""

    def __init__(self, verdict: str, reason: str) -> None:
        super().__init__(reason)
        self.verdict, self.reason = verdict, reason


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

    :class:`RunFinished` carries its own; a :class:`~config.errors.Diverged` (the plant's
    bounds or domain, the law's command) is ``diverged``; a
    :class:`~bus.errors.PeerSilentError` is ``aborted``; another
    :class:`~config.errors.HilrigError` is ``error`` (the project refused or lost something
    and said why); anything else is ``failed`` with
    :func:`failure_cause` (its traceback goes to stderr), never ``completed``
    (:class:`config.verdicts.Verdict`).
    """
    from bus.errors import PeerSilentError

    if isinstance(exc, RunFinished):
        return exc.verdict, exc.reason
    if isinstance(exc, Diverged):
        return Verdict.DIVERGED.value, exc.message()
    if isinstance(exc, PeerSilentError):
        return Verdict.ABORTED.value, str(exc)
    if isinstance(exc, HilrigError):
        return Verdict.ERROR.value, str(exc)
    import traceback

    traceback.print_exception(exc, file=sys.stderr)
    return Verdict.FAILED.value, failure_cause(exc)

