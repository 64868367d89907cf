"""Errors of the controller design: a design step that has no solution."""

from config.errors import HilrigError


class DesignError(HilrigError):
    """A controller or observer design step failed (uncontrollable, unobservable, unstable)."""
