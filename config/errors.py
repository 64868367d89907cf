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
