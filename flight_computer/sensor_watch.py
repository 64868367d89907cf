"""The flight computer's view of the plant's sensor frames in real time: newest, age, staleness.

Each sensor frame's newest values are kept with their arrival (:meth:`SensorWatch.receive`).
A sample takes them merged (:func:`bus.catalog.merge_frames`) with the age of the oldest
(:meth:`SensorWatch.newest`).  A sample whose sensors are older than ``stale_limit_s`` is
*stale*: counted, and its first one after fresh ones an event, as is the return to fresh.
Sensors older than ``silence_s`` end the run ``aborted`` (the plant is gone).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from bus.catalog import merge_frames
from bus.runtime.run_end import RunFinished
from config.verdicts import Verdict


class SensorWatch:
    """The newest sensor frames and their staleness.

    Parameters
    ----------
    frames : sequence of str
        The sensor frames a sample needs (:func:`bus.catalog.sensor_frames`).
    stale_limit_s : float
        Age beyond which a sample's sensors are stale.
    silence_s : float
        Age that ends the run (``bus.lockstep.peer_timeout_s``).
    """

    def __init__(self, frames: Sequence[str], stale_limit_s: float, silence_s: float) -> None:
        self.frames = tuple(frames)
        self.stale_limit_s = stale_limit_s
        self.silence_s = silence_s
        self.stale_samples = 0
        self._values: dict[str, Mapping[str, float]] = {}
        self._at: dict[str, float] = {}
        self._stale = False

    def receive(self, frame: str, values: Mapping[str, float], arrival_s: float) -> None:
        """A sensor frame's values and its arrival (``time.monotonic``)."""
        self._values[frame] = values
        self._at[frame] = arrival_s

    def heard_all(self) -> bool:
        """Whether every sensor frame has come at least once."""
        return len(self._values) == len(self.frames)

    def newest(self, sample_s: float) -> tuple[dict[str, float], float]:
        """The newest frames' signals merged, and the age of the oldest at ``sample_s``."""
        return merge_frames(self.frames, self._values), sample_s - min(self._at.values())

    def check(self, age: float) -> tuple[str, str] | None:
        """Count a stale sample; the event ``(kind, detail)`` when the staleness changes."""
        if age > self.stale_limit_s:
            self.stale_samples += 1
            if not self._stale:
                self._stale = True
                return ("stale_sensors", f"newest sensor frame {age * 1e3:.1f} ms old "
                                         f"(> {self.stale_limit_s * 1e3:.1f} ms)")
        elif self._stale:
            self._stale = False
            return "sensors_fresh", f"sensor age back to {age * 1e3:.1f} ms"
        return None

    def check_silence(self, age: float, t: float) -> None:
        """Raise :class:`RunFinished` (``aborted``) for sensors older than ``silence_s`` at
        the sample of time ``t``."""
        if age > self.silence_s:
            raise RunFinished(Verdict.ABORTED, f"plant silent for {age:.1f} s "
                                             f"(> {self.silence_s} s) at t={t:.3f} s")
