"""Shared base for every typed config section (pydantic v2, unknown keys refused)."""

from pydantic import BaseModel, ConfigDict


class StrictModel(BaseModel):
    """A config section: unknown keys, wrong types and bad values are refused.

    ``strict=True`` keeps YAML strings from being silently coerced into numbers; integers are
    still accepted where a float is expected.
    """

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, validate_default=True)
