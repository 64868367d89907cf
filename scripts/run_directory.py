"""Run directories: one folder per run with its config, CSVs, plots and summary."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from config.errors import ConfigError
from config.full_config import RigConfig
from scripts.jsonable import to_jsonable

DEFAULT_RUNS_ROOT = Path("runs")


def new_run_dir(
    name: str, root: str | Path | None = None, explicit: str | Path | None = None
) -> Path:
    """Create ``<root>/<UTC time>-<name>`` (or ``explicit``) and return it.

    Raises
    ------
    ConfigError
        The path exists and is not a directory, or cannot be created (naming it and why).
    """
    if explicit is not None:
        path = Path(explicit)
    else:
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        path = Path(root or DEFAULT_RUNS_ROOT) / f"{stamp}-{name}"
        suffix = 1
        while path.exists():
            suffix += 1
            path = Path(root or DEFAULT_RUNS_ROOT) / f"{stamp}-{name}-{suffix}"
    if path.exists() and not path.is_dir():
        raise ConfigError(f"run directory {path} exists and is not a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"run directory {path} cannot be created: {exc.strerror}") from None
    return path


def write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` as indented JSON (numpy values converted)."""
    path = Path(path)
    path.write_text(json.dumps(to_jsonable(data), indent=2) + "\n")
    return path


def write_config(directory: str | Path, cfg: RigConfig, extra: dict | None = None) -> Path:
    """The resolved config of a run, ``config.json``."""
    return write_json(
        Path(directory) / "config.json", {**cfg.model_dump(mode="json"), **(extra or {})}
    )
