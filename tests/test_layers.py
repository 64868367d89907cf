"""The packages' layers (docs/design/layers.md): every import of the product points down.

Each module of the five product packages is parsed (``ast``, so imports inside functions and
under ``TYPE_CHECKING`` count too) and each import of a project module is checked against the
layers, lowest first::

    config.errors < config < bus < bus.runtime < bus.telemetry | bus.dashboard | plant_sim
                  | flight_computer
                  < scripts (shared helpers) < scripts.offline < scripts.rig | scripts.campaign
                  < scripts.soak < scripts.cli

A module may import its own room (the longest matching name of :data:`LAYERS`) and any lower
layer; rooms on one level never import each other, except that the flight computer's design
modules (:data:`FC_DESIGN`) may import ``plant_sim`` to linearize it.  The other
``flight_computer`` modules (law, signals, node, stored design ...) import neither ``plant_sim``
nor a design module; with the rule that no lower layer imports ``plant_sim``, the flight
computer's process never loads the plant model.
"""

from __future__ import annotations

import ast
import textwrap
from pathlib import Path

import pytest

from tests.rig_cli import REPO

PACKAGES = ("config", "bus", "plant_sim", "flight_computer", "scripts")
"""The product packages (what ``pip install`` installs)."""

LAYERS = {
    "config.errors": 0,
    "config": 1,
    "bus": 2,
    "bus.runtime": 3,
    "bus.telemetry": 4,
    "bus.dashboard": 4,
    "plant_sim": 4,
    "flight_computer": 4,
    "scripts": 5,
    "scripts.offline": 6,
    "scripts.rig": 7,
    "scripts.campaign": 7,
    "scripts.soak": 8,
    "scripts.cli": 9,
}
"""Room -> level; a module belongs to the room with the longest matching name."""

ROOMS = {"bus.fault_proxy": "bus.runtime", "bus.zenoh_router": "bus.runtime"}
"""Modules of ``bus/`` in the node runtime's room: the fault proxy and the Zenoh router are
processes built on the runtime's signal handling (and arguments)."""

FC_DESIGN = frozenset({
    "flight_computer.lqr_design", "flight_computer.observer_design", "flight_computer.factory",
    "flight_computer.analysis", "flight_computer.scheduling", "flight_computer.sensitivity",
})
"""Flight-computer modules that design from the plant model (and so may import ``plant_sim``)."""


ENGINES = ("scripts.offline", "scripts.rig", "scripts.campaign", "scripts.soak")
"""The run engines, one subpackage of ``scripts`` each; ``scripts`` itself keeps only the helpers
every engine and the CLI share (:data:`SHARED`)."""

SHARED = frozenset({"scripts", "scripts.jsonable", "scripts.run_directory"})
"""The modules of the ``scripts`` room itself."""


def room(module: str) -> str:
    """The room of ``module``: :data:`ROOMS`, else the longest name of :data:`LAYERS` it is in."""
    if module in ROOMS:
        return ROOMS[module]
    parts = module.split(".")
    for n in range(len(parts), 0, -1):
        if ".".join(parts[:n]) in LAYERS:
            return ".".join(parts[:n])
    raise KeyError(module)


def modules(root: Path) -> dict[str, Path]:
    """Dotted name -> file of every module of the product packages under ``root``."""
    found = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


def imports(name: str, path: Path, known: dict[str, Path]) -> list[tuple[int, str]]:
    """``(line, module)`` of every project module that ``name`` (at ``path``) imports."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            # ``from pkg import sub`` imports the module pkg.sub when there is one
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base
                       for a in node.names]
        else:
            continue
        found += [(node.lineno, t) for t in dict.fromkeys(targets) if t.split(".")[0] in PACKAGES]
    return found


def violations(root: Path) -> list[str]:
    """Every import under ``root`` against the layers, as ``file:line: a imports b (why)``."""
    known = modules(root)
    found = []
    for name, path in known.items():
        mine = room(name)
        for line, target in imports(name, path, known):
            theirs = room(target)
            why = None
            if theirs == mine:
                pass
            elif LAYERS[theirs] > LAYERS[mine]:
                why = f"{mine} (level {LAYERS[mine]}) is below {theirs} (level {LAYERS[theirs]})"
            elif LAYERS[theirs] == LAYERS[mine] and not (
                name in FC_DESIGN and theirs == "plant_sim"
            ):
                why = f"{mine} and {theirs} are rooms of one level"
            if mine == "flight_computer" and name not in FC_DESIGN and (
                theirs == "plant_sim" or target in FC_DESIGN
            ):
                why = "the flight computer's law, signals and node never use the plant model"
            if why:
                where = path.relative_to(root)
                found.append(f"{where}:{line}: {name} imports {target} ({why})")
    return found


def test_the_product_imports_only_down_the_layers():
    assert violations(REPO) == []


def import_cycle(root: Path, package: str) -> list[str]:
    """One circle of imports among the modules of ``package`` (``[]`` if there is none).

    Every import counts, at the top, inside a function or under ``TYPE_CHECKING``: a module
    never needs one of its own importers.
    """
    known = modules(root)
    inside = {name for name in known if name == package or name.startswith(package + ".")}
    graph = {name: sorted({t for _, t in imports(name, known[name], known) if t in inside})
             for name in sorted(inside)}
    done: set[str] = set()

    def visit(name: str, path: list[str]) -> list[str]:
        if name in path:
            return [*path[path.index(name):], name]
        if name in done:
            return []
        for target in graph[name]:
            if cycle := visit(target, [*path, name]):
                return cycle
        done.add(name)
        return []

    for name in graph:
        if cycle := visit(name, []):
            return cycle
    return []


@pytest.mark.parametrize("package", PACKAGES)
def test_the_modules_of_a_package_import_no_circle(package):
    assert import_cycle(REPO, package) == []


def test_a_circle_of_imports_is_named(tmp_path):
    tree = _tree(tmp_path, {"bus/transport.py": "def f():\n    from bus.faults import x\n",
                            "bus/faults.py": "from bus.transport import Transport\n"})
    assert import_cycle(tree, "bus") == ["bus.faults", "bus.transport", "bus.faults"]


def test_every_product_module_is_in_a_room():
    names = modules(REPO)
    assert {"config.errors", "bus.runtime.arguments", "scripts.cli.main", "bus.backends",
            "bus.freshness", "bus.fault_spec", "bus.fault_injection", "scripts.offline.harness",
            "scripts.rig.rig_runner", "scripts.soak.soak", "scripts.campaign.campaign",
            } <= set(names)
    assert all(room(name) for name in names)


def test_every_engine_module_is_in_its_engine():
    """``scripts/`` holds the engines' subpackages, the CLI and the shared helpers only."""
    names = modules(REPO)
    assert set(ENGINES) <= set(names)
    assert {name for name in names if room(name) == "scripts"} == SHARED


def test_the_base_types_and_the_table_import_no_backend_and_no_faults():
    """``bus.transport`` (the base types) imports neither a backend nor the table; the table
    (``bus.backends``) names its backends but imports none (they load by name when chosen);
    neither imports the fault modules (faults are wrapped where a node opens its transport)."""
    from bus.backends import BACKENDS

    known = modules(REPO)
    backends = {target.partition(":")[0] for target in BACKENDS.values()}
    faults = {name for name in known if name.startswith("bus.fault")}
    for name, banned in (("bus.transport", {"bus.backends", *backends, *faults}),
                         ("bus.backends", backends | faults)):
        found = {target for _, target in imports(name, known[name], known)}
        assert not found & banned, f"{name} imports {sorted(found & banned)}"


def _tree(root: Path, files: dict[str, str]) -> Path:
    for package in PACKAGES:
        (root / package).mkdir(parents=True, exist_ok=True)
        (root / package / "__init__.py").touch()
    for relative, text in files.items():
        path = root / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))
    return root


ALLOWED = {
    "config/loader.py": "from config.errors import ConfigError\n",
    "bus/codec.py": "from config import loader\nimport config.errors\n",
    "bus/runtime/__init__.py": "",
    "bus/runtime/node_base.py": "from bus import codec\n",
    "plant_sim/node.py": "from bus.runtime.node_base import x\nfrom . import model\n",
    "plant_sim/model.py": "",
    "flight_computer/lqr_design.py": "from plant_sim.model import f\n",
    "flight_computer/law.py": "from flight_computer.signals import Measurement\n",
    "flight_computer/signals.py": "",
    "scripts/offline/harness.py": "import plant_sim.model\nimport flight_computer.law\n",
    "scripts/offline/offline_run.py": "from scripts.run_directory import new_run_dir\n",
    "scripts/rig/run_judge.py": "from scripts.offline.metrics import summarize\n",
    "scripts/soak/soak.py": "from scripts.rig.rig_runner import run_rig\n",
    "scripts/cli/__init__.py": "",
    "scripts/cli/cmd_x.py": "from scripts.offline.harness import simulate\n",
}


def test_a_tree_that_keeps_the_layers_passes(tmp_path):
    assert violations(_tree(tmp_path, ALLOWED)) == []


@pytest.mark.parametrize("path, text, words", [
    ("config/errors.py", "from config.loader import load_config\n", "config.errors (level 0)"),
    ("config/loader.py", "import bus.codec\n", "config (level 1) is below bus"),
    ("bus/codec.py", "def f():\n    from bus.runtime.node_base import x\n",
     "bus (level 2) is below bus.runtime"),
    ("bus/runtime/node_base.py", "from plant_sim import model\n", "is below plant_sim"),
    ("plant_sim/node.py", "from flight_computer.law import ControlLaw\n", "rooms of one level"),
    ("flight_computer/law.py", "from plant_sim.model import f\n", "never use the plant model"),
    ("flight_computer/signals.py", "from . import lqr_design\n", "never use the plant model"),
    ("scripts/offline/harness.py", "from scripts.cli.cmd_x import run\n",
     "scripts.offline (level 6) is below scripts.cli"),
    ("scripts/offline/harness.py", "from scripts.rig.run_records import read_csv\n",
     "scripts.offline (level 6) is below scripts.rig"),
    ("scripts/rig/run_judge.py", "from scripts.campaign.campaign import run_campaign\n",
     "rooms of one level"),
    ("scripts/run_directory.py", "from scripts.soak.soak import run_soak\n",
     "scripts (level 5) is below scripts.soak"),
    ("bus/telemetry/node.py", "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
     "    from flight_computer.law import Command\n", "rooms of one level"),
])
def test_an_import_against_the_layers_is_named(tmp_path, path, text, words):
    tree = _tree(tmp_path, {**ALLOWED, "flight_computer/lqr_design.py": "", path: text})
    found = violations(tree)
    assert len(found) == 1, found
    assert found[0].startswith(f"{path}:") and words in found[0], found
