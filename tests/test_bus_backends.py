"""The backend table (bus.backends): backends by name, loaded when chosen, no faults inside."""

from __future__ import annotations

import subprocess
import sys
from typing import get_args

import pytest

from bus.backends import BACKENDS, open_transport, transport_class
from bus.can_transport import CanTransport
from bus.errors import BusError
from bus.fault_injection import FAULT_ENV
from bus.fault_spec import FaultSpec
from bus.faults import FaultPlan
from bus.transport import Transport
from config.bus_schema import BusConfig, CanSettings
from tests.rig_cli import REPO


def _loaded_after(modules: str) -> set[str]:
    """Which of python-can, zenoh and the backend modules a fresh interpreter has loaded
    after importing ``modules``."""
    code = (f"import sys, {modules}; print(' '.join(m for m in ('can', 'zenoh', "
            f"'bus.can_transport', 'bus.zenoh_transport') if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True,
                            text=True, timeout=60, check=True)
    return set(result.stdout.split())


def test_the_base_types_the_table_and_the_recorder_load_no_driver():
    assert _loaded_after("bus.transport, bus.backends, bus.recording") == set()


def test_a_node_loads_no_backend_before_it_opens_one():
    # python-can itself comes with cantools (the codec's DBC library imports it)
    assert _loaded_after("bus.runtime.node_base") <= {"can"}


def test_the_table_names_every_transport_of_the_config():
    assert tuple(BACKENDS) == get_args(BusConfig.model_fields["transport"].annotation)
    for name in BACKENDS:
        assert issubclass(transport_class(name), Transport)


def test_an_unknown_transport_names_the_known_ones():
    with pytest.raises(BusError, match=r"unknown transport 'carrier-pigeon'; choose from "
                                       r"zenoh, can"):
        transport_class("carrier-pigeon")
    with pytest.raises(BusError, match="unknown transport 'pigeon'"):
        open_transport(BusConfig.model_construct(transport="pigeon"), "plant")


def test_the_factory_injects_no_faults_whatever_the_environment(monkeypatch, tmp_path):
    plan = FaultPlan(FaultSpec(drop=0.5), 1, str(tmp_path))
    monkeypatch.setenv(FAULT_ENV, plan.to_json())
    config = BusConfig(transport="can", can=CanSettings(interface="virtual",
                                                       channel="backends_test"))
    with open_transport(config, "plant") as transport:
        assert type(transport) is CanTransport
    assert not list(tmp_path.iterdir())
