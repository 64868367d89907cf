"""Typed settings of the live dashboard (``dashboard:`` in ``config/dashboard.yaml``).

Where the page is served, how often its charts sample the bus and update, and how much of
the run they keep.  Every field has a default.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import Field, model_validator

from config.strict_model import StrictModel


class DashboardSettings(StrictModel):
    """The ``dashboard`` section.

    Attributes
    ----------
    host : str
        Address the page is served on (``127.0.0.1``: this host only; a container serves
        on ``0.0.0.0`` behind a port published on the host's loopback).
    port : int
        TCP port of the page (``rig up --dashboard --port``).
    sample_hz : float
        Rows per second the charts keep: the newest bus values at each tick [Hz].
    update_hz : float
        Updates per second pushed to each open page (at least 10 for a smooth strip chart).
    keep_s : float
        Seconds of rows kept for the *whole run* window (older rows roll off) [s].
    """

    host: Annotated[str, Field(min_length=1)] = "127.0.0.1"
    port: Annotated[int, Field(ge=1, le=65535)] = 8050
    sample_hz: Annotated[float, Field(gt=0, le=200)] = 25.0
    update_hz: Annotated[float, Field(ge=10, le=60)] = 12.0
    keep_s: Annotated[float, Field(gt=0, le=86400)] = 900.0

    @model_validator(mode="after")
    def _rows_per_update(self) -> DashboardSettings:
        if self.sample_hz < self.update_hz:
            raise ValueError(f"dashboard.sample_hz = {self.sample_hz:g} must be at least "
                             f"dashboard.update_hz = {self.update_hz:g} (a row per update)")
        return self
