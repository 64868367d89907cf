"""The project's one exception hierarchy.

Every error that hilrig raises on purpose derives from :class:`HilrigError`, so an
operator tool can catch it once and print its message without a traceback.  Messages
name the file/key, the frame/signal or the design step, and the allowed range.
"""


class HilrigError(Exception):
    """Base class of every deliberate hilrig error."""


class ConfigError(HilrigError, ValueError):
    """A configuration file, key or override is missing, unknown, mistyped or out of range."""


class ModelDomainError(HilrigError, ArithmeticError):
    """The aircraft model was evaluated outside its physical domain (non-finite, V <= 0, ...)."""


class TrimError(HilrigError):
    """No equilibrium exists within the controls' limits (the message says which control)."""


class DesignError(HilrigError):
    """A controller or observer design step failed (uncontrollable, unobservable, unstable)."""


class BusError(HilrigError):
    """A frame could not be encoded, decoded or delivered; or a transport failed."""


class PeerSilentError(BusError):
    """A lockstep peer stopped answering (the message names the side, the frame and the step)."""
