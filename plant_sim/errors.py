"""Errors of the aircraft model: evaluation outside its domain, no equilibrium, divergence."""

from config.errors import HilrigError


class ModelDomainError(HilrigError, ArithmeticError):
    """The aircraft model was evaluated outside its physical domain (non-finite, V <= 0, ...)."""


class TrimError(HilrigError):
    """No equilibrium exists within the controls' limits (the message says which control)."""


class Diverged(HilrigError):
    """The aircraft left the divergence bounds, or the model's domain (``domain``).

    Parameters
    ----------
    detail : str
        What left where (the state, its value and range; or the domain error).
    t_s : float
        The plant's time when it was found [s].
    domain : bool
        The model's domain was left (the integration could not go on).
    """

    def __init__(self, detail: str, t_s: float, domain: bool = False) -> None:
        super().__init__(detail)
        self.detail, self.t_s, self.domain = detail, t_s, domain

    def message(self, t_s: float | None = None, spaced: bool = False) -> str:
        """The run's reason: ``t=...: detail`` (at ``t_s``, default the plant's time;
        ``spaced``: ``t = ...``, the offline runs' spelling)."""
        equals = " = " if spaced else "="
        when = f"t{equals}{self.t_s if t_s is None else t_s:.3f} s"
        return f"model domain left at {when}: {self.detail}" if self.domain else \
            f"{when}: {self.detail}"
