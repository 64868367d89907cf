"""The compiled law step is bit-identical to the NumPy law it replaced, on recorded runs.

``tests/data/law_reference.npz`` holds, for four law configurations and two scenarios, the
inputs (quantized measurements, set points) of a 10 s closed-loop run and every output of the
law as it was before the compiled kernel (commit 0675fda): commands, saturation flags,
integrators, estimates and the observer state.

Replaying the inputs through today's law must give, bit for bit, the float64 values of that
NumPy law (``tests/numpy_law.py``, commit 0675fda's step on the same gains) on this machine.
The design behind the gains comes from LAPACK, whose results differ in the last bits between
CPU kinds (OpenBLAS picks its kernels per CPU: on an AMD EPYC without AVX-512 the recorded
outputs are reproduced to 4e-9 relative, not bit for bit), so the recording itself is matched
bit for bit where this machine designs as the recording machine did, and within that
rounding everywhere (which shows that ``tests/numpy_law.py`` is the recorded law).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from config import load_config
from config.scenario_catalog import controller_config, load_scenario
from flight_computer.factory import build_law
from flight_computer.signals import CHANNELS, Measurement, Setpoint
from tests.numpy_law import NumpyLaw

REFERENCE = np.load(Path(__file__).parent / "data" / "law_reference.npz")
CASES = sorted({key.rsplit("__", 1)[0] for key in REFERENCE.files})
DESIGN_ROUNDING = 1e-7
"""Relative difference allowed between the recording and this machine's replay (the design's
last-bit differences between CPU kinds, grown through 10 s of closed-loop samples)."""


def _law(case: str):
    name, scenario = case.split("__")
    overrides = [str(o) for o in REFERENCE[f"{case}__overrides"]]
    full_state = "full_state" in name
    cfg = load_config(overrides=overrides)
    scenario = load_scenario(scenario + ("-full-state" if full_state else ""))
    return build_law(controller_config(cfg, scenario)), full_state


def _replay(case: str, law, full_state: bool) -> np.ndarray:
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
def test_law_outputs_bit_identical_to_the_numpy_law(case):
    law, full_state = _law(case)
    expected = _replay(case, NumpyLaw(law), full_state)
    got = _replay(case, law, full_state)
    assert got.shape == expected.shape
    # bit for bit: compare the raw float64 bytes (NaN marks the absent observer state)
    assert got.tobytes() == expected.tobytes(), np.argwhere(got != expected)[:5]


@pytest.mark.parametrize("case", CASES)
def test_the_numpy_law_is_the_recorded_one(case):
    expected = REFERENCE[f"{case}__out"]
    law, full_state = _law(case)
    got = _replay(case, NumpyLaw(law), full_state)
    assert got.shape == expected.shape
    if got.tobytes() != expected.tobytes():  # another CPU kind: the design's last bits
        np.testing.assert_allclose(got, expected, rtol=DESIGN_ROUNDING, atol=1e-12)
        assert (got[:, 9:] == expected[:, 9:]).all()  # the same samples saturate


def test_reference_covers_saturation_and_every_mode():
    """The recording exercises clipping, both measurement modes and the one-sample delay."""
    assert any(REFERENCE[f"{c}__out"][:, 9:].any() for c in CASES)
    modes = {c.split("__")[0] for c in CASES}
    assert {"observer", "full_state", "observer_trapezoid_delay"} <= modes
