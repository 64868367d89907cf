"""Errors of the aircraft model: evaluation outside its domain, no equilibrium."""

from config.errors import HilrigError


class ModelDomainError(HilrigError, ArithmeticError):
    """The aircraft model was evaluated outside its physical domain (non-finite, V <= 0, ...)."""


class TrimError(HilrigError):
    """No equilibrium exists within the controls' limits (the message says which control)."""
