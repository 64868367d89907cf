"""Errors of the aircraft model: evaluation outside its domain, no equilibrium, divergence
(:class:`~config.errors.Diverged`, the run's ending shared with the flight computer)."""

from config.errors import Diverged, HilrigError

__all__ = ["Diverged", "ModelDomainError", "TrimError"]


class ModelDomainError(HilrigError, ArithmeticError):
    """The aircraft model was evaluated outside its physical domain (non-finite, V <= 0, ...)."""


class TrimError(HilrigError):
    """No equilibrium exists within the controls' limits (the message says which control)."""
