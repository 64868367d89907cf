"""Errors of what crosses between processes: frames, codecs, transports, the lockstep peer."""

from config.errors import HilrigError


class BusError(HilrigError):
    """A frame could not be encoded, decoded or delivered; or a transport failed."""


class PeerSilentError(BusError):
    """A lockstep peer stopped answering (the message names the side, the frame and the step)."""
