"""The linearized aircraft, with the :class:`~plant_sim.plant.Plant` interface (``--linear``).

``xdot = A (x - x_e) + B (u - u_e) + d`` about the plant's own equilibrium, integrated
exactly (matrix exponential) over each interval the controls are held.  Used to separate what
the nonlinearity does from what sampling, quantization and delay do.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm

from plant_sim.linearize import analytic_jacobians
from plant_sim.plant import Plant


@dataclass
class LinearPlant(Plant):
    """Same interface as :class:`Plant`; linear about ``(point_x, point_u)``.

    ``point_x, point_u`` is the plant's own equilibrium (which differs from the controller's trim
    ``trim_u`` when the scenario shifts a plant parameter).
    """

    point_x: np.ndarray | None = None
    point_u: np.ndarray | None = None
    _a: np.ndarray = field(init=False, repr=False)
    _b: np.ndarray = field(init=False, repr=False)
    _cache: dict = field(init=False, repr=False, default_factory=dict)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.point_x is None or self.point_u is None:
            raise ValueError(
                "LinearPlant needs point_x and point_u, the point it is linearized about"
            )
        self.point_x = np.array(self.point_x, dtype=float)
        self.point_u = np.array(self.point_u, dtype=float)
        self._a, self._b = analytic_jacobians(self.point_x, self.point_u, self.params)

    def _transition(self, duration_s: float) -> tuple[np.ndarray, np.ndarray]:
        key = round(duration_s, 12)
        if key not in self._cache:
            n = 5
            block = np.zeros((2 * n, 2 * n))
            block[:n, :n] = self._a
            block[:n, n:] = np.eye(n)
            exp = expm(block * duration_s)
            self._cache[key] = (exp[:n, :n], exp[:n, n:])
        return self._cache[key]

    def advance(self, duration_s: float) -> None:
        """Exact solution over ``duration_s`` with the controls held."""
        if duration_s <= 0.0:
            return
        phi, gamma = self._transition(duration_s)
        forcing = self._b @ (self.u - self.point_u) + self.disturbance
        self.x = self.point_x + phi @ (self.x - self.point_x) + gamma @ forcing
        self.time_s += duration_s

    def step(self) -> None:
        """One step of h."""
        self.advance(self.step_s)
