"""Stop signals of a node process: SIGTERM/SIGINT set an event that remembers the signal."""

from __future__ import annotations

import signal
import threading
from collections.abc import Sequence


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



def signal_name(stop: threading.Event) -> str:
    """The signal that set ``stop`` (:func:`stop_on_signals`), or ``request``."""
    return getattr(stop, "signal_name", None) or "request"
