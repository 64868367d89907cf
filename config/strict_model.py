"""Shared base for every typed config section (pydantic v2, unknown keys refused)."""

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

TEXT_MAX_LENGTH = 4096
"""Longest text of any config field (a path's limit on Linux, ``PATH_MAX``)."""

#: A [min, max] pair; YAML gives lists, so the tuple is validated in lax mode.
Pair = Annotated[tuple[float, float], Field(strict=False)]


class StrictModel(BaseModel):
    """A config section: unknown keys, wrong types and bad values are refused.

    ``strict=True`` keeps YAML strings from being silently coerced into numbers; integers are
    still accepted where a float is expected.  Non-finite numbers (``.nan``, ``.inf``) are
    refused in every numeric field, and a text longer than :data:`TEXT_MAX_LENGTH` in every
    text field.
    """

    model_config = ConfigDict(
        extra="forbid", strict=True, frozen=True, validate_default=True, allow_inf_nan=False,
        str_max_length=TEXT_MAX_LENGTH,
    )


def check_pair(name: str, pair: tuple[float, float]) -> None:
    """Refuse a [min, max] pair whose min is not below its max (message names the field)."""
    low, high = pair
    if not low < high:
        raise ValueError(f"{name} must be [min, max] with min < max, got [{low}, {high}]")
