"""Errors of the flight computer: a design step that has no solution, a command not finite."""

from config.errors import Diverged, HilrigError


class DesignError(HilrigError):
    """A controller or observer design step failed (uncontrollable, unobservable, unstable)."""


class CommandNotFinite(Diverged):
    """The law met a non-finite input or gave a non-finite command (the plant's values grew
    past what the arithmetic holds): the run has diverged
    (:func:`flight_computer.sampling.law_sample`)."""
