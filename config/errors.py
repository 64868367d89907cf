"""The base of the project's exception hierarchy (the bottom layer: imports nothing of hilrig).

Every error that hilrig raises on purpose derives from :class:`HilrigError`, so an
operator tool can catch it once and print its message without a traceback.  Messages
name the file/key, the frame/signal or the design step, and the allowed range.  Each
package defines its own errors beside its code (``bus.errors``, ``plant_sim.errors``,
``flight_computer.errors``) on this base.
"""


class HilrigError(Exception):
    """Base class of every deliberate hilrig error."""


class ConfigError(HilrigError, ValueError):
    """A configuration file, key or override is missing, unknown, mistyped or out of range."""


class Diverged(HilrigError):
    """A run's loop left where it can go on, at a time: the aircraft outside the divergence
    bounds or the model's domain (``plant_sim``), the law's command not finite
    (``flight_computer``).  The run's verdict is ``diverged``.

    Parameters
    ----------
    detail : str
        What left where (the state, its value and range; the domain error; the inputs).
    t_s : float
        The run's time when it was found [s].
    domain : bool
        The model's domain was left (the integration could not go on).
    """

    def __init__(self, detail: str, t_s: float, domain: bool = False) -> None:
        super().__init__(detail)
        self.detail, self.t_s, self.domain = detail, t_s, domain

    def message(self, spaced: bool = False) -> str:
        """The run's reason: ``t=...: detail`` (``spaced``: ``t = ...``, the offline runs'
        spelling)."""
        when = f"t{' = ' if spaced else '='}{self.t_s:.3f} s"
        return f"model domain left at {when}: {self.detail}" if self.domain else \
            f"{when}: {self.detail}"
