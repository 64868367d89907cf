"""The compiled law step is bit-identical to the NumPy law it replaced, on recorded runs.

``tests/data/law_reference.npz`` holds, for four law configurations and two scenarios, the
inputs (quantized measurements, set points) of a 10 s closed-loop run and every output of the
law as it was before the compiled kernel (commit 0675fda): commands, saturation flags,
integrators, estimates and the observer state.  Replaying the inputs through today's law must
give the same float64 values bit for bit.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from config import load_config
from config.scenario_catalog import controller_config, load_scenario
from flight_computer.factory import build_law
from flight_computer.signals import CHANNELS, Measurement, Setpoint

REFERENCE = np.load(Path(__file__).parent / "data" / "law_reference.npz")
CASES = sorted({key.rsplit("__", 1)[0] for key in REFERENCE.files})


def _replay(case: str) -> np.ndarray:
    name, scenario = case.split("__")
    overrides = [str(o) for o in REFERENCE[f"{case}__overrides"]]
    full_state = "full_state" in name
    cfg = load_config(overrides=overrides)
    scenario = load_scenario(scenario + ("-full-state" if full_state else ""))
    law = build_law(controller_config(cfg, scenario))
    v_ref, th_ref = REFERENCE[f"{case}__setpoint"]
    rows = []
    for m in REFERENCE[f"{case}__meas"]:
        c = law.step(
            Measurement(V=m[1], theta=m[2], H=m[4], alpha=m[0] if full_state else None,
                        q=m[3] if full_state else None),
            Setpoint(V_ref=float(v_ref), theta_ref=float(th_ref)),
        )  # fmt: skip
        w2 = c.state.w2 if c.state.w2 is not None else np.full(2, np.nan)
        flags = [ch in c.saturated for ch in CHANNELS]
        state = c.state
        rows.append([c.elevator_rad, c.flap_rad, c.throttle, state.x6, state.x7,
                     state.alpha_hat, state.q_hat, *w2, *flags])  # fmt: skip
    return np.array(rows)


@pytest.mark.parametrize("case", CASES)
def test_law_outputs_bit_identical_to_recorded_run(case):
    expected = REFERENCE[f"{case}__out"]
    got = _replay(case)
    assert got.shape == expected.shape
    # bit for bit: compare the raw float64 bytes (NaN marks the absent observer state)
    assert got.tobytes() == expected.tobytes(), np.argwhere(got != expected)[:5]


def test_reference_covers_saturation_and_every_mode():
    """The recording exercises clipping, both measurement modes and the one-sample delay."""
    assert any(REFERENCE[f"{c}__out"][:, 9:].any() for c in CASES)
    modes = {c.split("__")[0] for c in CASES}
    assert {"observer", "full_state", "observer_trapezoid_delay"} <= modes
