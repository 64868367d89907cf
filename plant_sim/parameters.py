"""The aircraft's parameters as one float vector, the form the compiled model takes.

The index constants name each entry, so the model reads ``p[CLA]`` rather than a magic number,
and a parameter can be addressed by name (``"Xcg"``, ``"rho"``) for sensitivity studies.
"""

from __future__ import annotations

import numpy as np

from config.aircraft_schema import AircraftConfig
from config.errors import ConfigError

#: Names of the parameter vector's entries, in order (AircraftConfig field names).
PARAMETER_NAMES: tuple[str, ...] = (
    "Cl0", "Cla", "Clf", "Cd0", "Cdcl", "Cdf", "Cm0", "Cmcl0", "Cme", "Cmf",
    "Cpo", "Cph", "Cpn", "Cpnt", "Cbo", "Cbn", "Cbp", "Cbh", "Cto", "Ctv", "Cth", "Ctvh",
    "N", "Ne", "W", "Iyy", "S", "c", "Xcg", "rho", "g",
)  # fmt: skip

(
    CL0, CLA, CLF, CD0, CDCL, CDF, CM0, CMCL0, CME, CMF,
    CPO, CPH, CPN, CPNT, CBO, CBN, CBP, CBH, CTO, CTV, CTH, CTVH,
    N_RPM, NE, W, IYY, S, C, XCG, RHO, G,
) = range(len(PARAMETER_NAMES))  # fmt: skip


def parameter_vector(aircraft: AircraftConfig) -> np.ndarray:
    """Pack an :class:`AircraftConfig` into the model's float64 parameter vector."""
    return np.array([float(getattr(aircraft, name)) for name in PARAMETER_NAMES])


def parameter_index(name: str) -> int:
    """Index of parameter ``name`` in the vector; a clear error lists the valid names."""
    try:
        return PARAMETER_NAMES.index(name)
    except ValueError:
        raise ConfigError(
            f"unknown model parameter {name!r}; allowed: {', '.join(PARAMETER_NAMES)}"
        ) from None
