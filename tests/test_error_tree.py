"""One exception hierarchy: every error the product defines derives from HilrigError.

An operator tool catches :class:`~config.errors.HilrigError` once and prints its message;
an error class on a bare built-in base would escape it as a traceback.
"""

from __future__ import annotations

import ast
import builtins

from bus.errors import BusError
from bus.ports import PortInUse
from config.errors import HilrigError
from plant_sim.errors import Diverged
from tests.rig_cli import REPO
from tests.test_layers import PACKAGES

ROOTS = {"config/errors.py": {"HilrigError"}, "bus/runtime/run_end.py": {"RunFinished"}}
"""Exception classes allowed on a built-in base: the tree's root, and one that is no error
(a node's run ends by raising its verdict)."""
STANDARD_LIBRARY_ONLY = {"scripts/vcan_guest.py"}
"""Modules that run under any ``python3`` without hilrig installed (their docstring says so)."""


def _bare_errors() -> list[str]:
    """``file: class`` of every class whose bases are only built-in exceptions."""
    found = []
    for package in PACKAGES:
        for path in sorted((REPO / package).rglob("*.py")):
            name = path.relative_to(REPO).as_posix()
            if name in STANDARD_LIBRARY_ONLY:
                continue
            for node in ast.walk(ast.parse(path.read_text(), name)):
                if not isinstance(node, ast.ClassDef) or not node.bases:
                    continue
                bases = [getattr(builtins, b.id, None) if isinstance(b, ast.Name) else None
                         for b in node.bases]
                if all(isinstance(b, type) and issubclass(b, Exception) for b in bases) \
                        and node.name not in ROOTS.get(name, ()):
                    found.append(f"{name}: {node.name}")
    return found


def test_every_product_error_is_in_the_tree():
    assert _bare_errors() == []


def test_divergence_and_a_taken_port_are_project_errors():
    assert issubclass(Diverged, HilrigError)
    assert issubclass(PortInUse, BusError)
    diverged = Diverged("V = 2000 ft/s outside [100, 1500]", 1.25)
    assert isinstance(diverged, HilrigError) and diverged.message() == (
        "t=1.250 s: V = 2000 ft/s outside [100, 1500]")
