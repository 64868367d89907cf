"""The stored-design format: a controller design as a JSON document, written and read here.

``rig design --save FILE`` and ``rig up`` write it (:func:`save_design`); the
flight-computer node reads it (:func:`read_design`) and runs its law
(:func:`law_from_document`), refused unless the design was made for the node's settings.
This module never designs (it does not import the plant model).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path

from config.errors import ConfigError
from config.full_config import RigConfig
from flight_computer.design_result import ControllerDesign, design_from_dict, design_to_dict
from flight_computer.law import ControlLaw

DESIGN_FORMAT = "hilrig-controller-design"
"""``format`` of a stored design (:func:`design_document`)."""
DESIGN_VERSION = 1
DESIGN_SECTIONS = ("aircraft", "flight_condition", "controller")
"""Config sections a design depends on (trim, linearization, weights, observer, law)."""
DESIGN_HINT = ("run `rig design --save design.json` with the run's --config, --set and "
               "--scenario, then start the node with --design design.json")
"""What the operator should do when the node has no (or the wrong) design."""


def _plain(obj):
    """JSON-normalized ``obj`` (tuples -> lists, ...), for comparing config sections."""
    return json.loads(json.dumps(obj))


def design_inputs(ctrl_cfg: RigConfig) -> dict:
    """The config sections of :data:`DESIGN_SECTIONS` as plain JSON (what a design assumed)."""
    dump = ctrl_cfg.model_dump(mode="json")
    return _plain({name: dump[name] for name in DESIGN_SECTIONS})


def design_document(design: ControllerDesign, ctrl_cfg: RigConfig,
                    scenario: str | None = None) -> dict:
    """The JSON document of a stored design (``rig design --save``, ``design.json``).

    Parameters
    ----------
    design : ControllerDesign
        Made from ``ctrl_cfg`` (at ``ctrl_cfg.controller.law.sample_time_s``).
    ctrl_cfg : RigConfig
        The flight computer's config (:func:`config.scenario_catalog.controller_config`).
    scenario : str, optional
        Scenario name, for the reader's information.

    Returns
    -------
    dict
        ``format``, ``version``, ``sample_time_s`` and ``computation_delay_s`` (the law's
        T and tau), ``law`` (the law settings it is for), ``inputs`` (the config sections it
        was made from, :data:`DESIGN_SECTIONS`), ``scenario`` and ``design``
        (:func:`flight_computer.design_result.design_to_dict`).
    """
    law = ctrl_cfg.controller.law
    return {
        "format": DESIGN_FORMAT, "version": DESIGN_VERSION,
        "sample_time_s": law.sample_time_s, "computation_delay_s": law.computation_delay_s,
        "mode": design.mode, "scenario": scenario, "law": _plain(law.model_dump(mode="json")),
        "inputs": design_inputs(ctrl_cfg), "design": design_to_dict(design),
    }  # fmt: skip


def _differences(stored, current, prefix: str = "") -> list[str]:
    if isinstance(stored, dict) and isinstance(current, dict):
        out = []
        for key in sorted(set(stored) | set(current)):
            name = f"{prefix}.{key}" if prefix else key
            if key not in stored or key not in current:
                where = "missing in the design" if key not in stored else "not in this config"
                out.append(f"{name} ({where})")
            else:
                out += _differences(stored[key], current[key], name)
        return out
    return [] if stored == current else [f"{prefix}: design {stored!r}, this run {current!r}"]


def read_design(path: str | os.PathLike) -> dict:
    """The stored design document at ``path`` (checked for its format, not yet its inputs)."""
    path = Path(path)
    try:
        document = json.loads(path.read_text())
    except OSError as exc:
        raise ConfigError(f"controller design {path}: cannot read it ({exc.strerror}); "
                          f"{DESIGN_HINT}") from None
    except ValueError as exc:
        raise ConfigError(f"controller design {path}: not JSON ({exc}); {DESIGN_HINT}") from None
    if not isinstance(document, dict) or document.get("format") != DESIGN_FORMAT:
        raise ConfigError(f"controller design {path}: not a {DESIGN_FORMAT!r} document; "
                          f"{DESIGN_HINT}")
    if document.get("version") != DESIGN_VERSION:
        raise ConfigError(f"controller design {path}: version {document.get('version')!r}, "
                          f"this node reads version {DESIGN_VERSION}; {DESIGN_HINT}")
    return document


def law_from_document(document: Mapping, ctrl_cfg: RigConfig, origin: str = "design") -> ControlLaw:
    """The control law of a stored design, refused unless it was made for ``ctrl_cfg``.

    Parameters
    ----------
    document : mapping
        A :func:`design_document` (e.g. from :func:`read_design`).
    ctrl_cfg : RigConfig
        The node's flight-computer config; the design's ``inputs`` must equal its
        :data:`DESIGN_SECTIONS` (so the stored design is the one ``rig design`` would make
        now, and the law is the same, bit for bit).
    origin : str
        Name of the document in messages (its path).

    Raises
    ------
    ConfigError
        The design was made for other settings (names up to 8 differing keys).
    """
    problems = _differences(document.get("inputs"), design_inputs(ctrl_cfg))
    if problems:
        more = f" (and {len(problems) - 8} more)" if len(problems) > 8 else ""
        raise ConfigError(
            f"controller design {origin} was made for other settings than this run's: "
            + "; ".join(problems[:8]) + more + f"; {DESIGN_HINT}"
        )
    try:
        design = design_from_dict(document["design"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"controller design {origin}: malformed 'design' ({exc!r}); "
                          f"{DESIGN_HINT}") from None
    return ControlLaw(design, ctrl_cfg.controller.law)


def save_design(path: str | os.PathLike, ctrl_cfg: RigConfig, design: ControllerDesign,
                scenario_name: str | None = None) -> dict:
    """Write the :func:`design_document` of ``design`` (made from ``ctrl_cfg``) to ``path``.

    Returns the document.
    """
    document = design_document(design, ctrl_cfg, scenario_name)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(document, indent=1) + "\n")
    return document
