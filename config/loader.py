"""Load the rig's YAML files into one validated :class:`RigConfig`, with ``--set`` overrides.

Every ``*.yaml`` file directly in the config directory holds one or more top-level sections
(``aircraft``, ``flight_condition``, ``controller``, ``bus`` ...).  Overrides use dotted keys,
``aircraft.Xcg=0.15``; their values are parsed as YAML, so ``[0, 1]`` and ``true`` work, and
so does every float notation (``5e-3``: :mod:`config.yaml_io`).  Duplicate keys and non-finite
numbers (``.nan``, ``.inf``) are refused.  Any
problem is a :class:`~config.errors.ConfigError` that names the file (or the ``--set``), the
key, the offending value and what is allowed.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, get_args, get_origin

from pydantic import BaseModel, ValidationError

from config.errors import ConfigError
from config.full_config import RigConfig
from config.yaml_io import parse_yaml, read_yaml

DEFAULT_CONFIG_DIR = Path(__file__).resolve().parent
SHOWN_CHARS = 80
"""Longest value an error message quotes (a longer one is cut, with its length)."""


def load_config(
    config_dir: str | Path | None = None, overrides: Iterable[str] = ()
) -> RigConfig:
    """Read, merge, override and validate the config.

    Parameters
    ----------
    config_dir : path, optional
        Directory of YAML files (default: the package's ``config/``).
    overrides : iterable of str
        ``"dotted.key=value"`` strings, applied in order after the files.

    Returns
    -------
    RigConfig
        The validated, frozen configuration.
    """
    directory = Path(config_dir) if config_dir is not None else DEFAULT_CONFIG_DIR
    tree, sources = _read_directory(directory)
    override_keys = apply_overrides(tree, overrides)
    return validate_tree(tree, sources, override_keys)


def apply_overrides(
    tree: dict[str, Any], overrides: Sequence[str], origin: str = "--set"
) -> dict[str, str]:
    """Apply ``dotted.key=value`` texts (YAML values) to a raw config tree, in place.

    The one parser of ``--set`` overrides (and of a scenario's ``overrides``).  ``origin``
    prefixes every error message and every returned origin (``--set``, ``scenario probe:``).

    Returns
    -------
    dict of str to str
        Dotted key -> ``"<origin> <text>"``, for :func:`validate_tree`'s error messages.
    """
    keys: dict[str, str] = {}
    for text in overrides:
        key, value = _parse_override(text, origin)
        _apply(tree, key, value, shown(text), origin)
        keys[key] = f"{origin} {cut(text)}"
    return keys


def with_setting(cfg: RigConfig, key: str, value: Any, origin: str) -> RigConfig:
    """``cfg`` with the dotted ``key`` replaced by ``value``, validated again.

    ``origin`` names where the value came from in error messages (``rig design --sample-time``).
    """
    tree = cfg.model_dump(mode="python")
    _apply(tree, key, value, shown(f"{key}={value!r}"))
    return validate_tree(tree, {}, {key: origin})


def validate_tree(
    tree: Mapping[str, Any],
    sources: Mapping[str, str] | None = None,
    override_keys: Mapping[str, str] | None = None,
) -> RigConfig:
    """Validate a raw config tree; errors name the source of each bad key.

    ``override_keys`` maps a dotted key to the origin of its value (``--set key=value``).
    """
    try:
        return RigConfig.model_validate(tree)
    except ValidationError as exc:
        lines = [
            _describe(err, tree, sources or {}, override_keys or {}) for err in exc.errors()
        ]
        raise ConfigError("invalid configuration:\n  " + "\n  ".join(lines)) from None


def _read_directory(directory: Path) -> tuple[dict[str, Any], dict[str, str]]:
    if directory.exists() and not directory.is_dir():
        raise ConfigError(f"config directory {directory} is a file; --config expects a "
                          f"directory of YAML files (like the package's config/)")
    if not directory.is_dir():
        raise ConfigError(f"config directory {directory} does not exist")
    tree: dict[str, Any] = {}
    sources: dict[str, str] = {}
    files = sorted(directory.glob("*.yaml"))
    if not files:
        raise ConfigError(f"config directory {directory} holds no *.yaml files")
    for path in files:
        content = read_yaml(path) or {}
        if not isinstance(content, dict):
            raise ConfigError(f"{path}: top level must be a mapping of sections")
        for section, body in content.items():
            if section in tree:
                raise ConfigError(
                    f"{path}: section {section!r} is already defined in {sources[section]}"
                )
            tree[section] = body
            sources[section] = str(path)
    return tree, sources


def cut(text: str, limit: int = SHOWN_CHARS) -> str:
    """``text`` for a message: cut to ``limit`` characters, with its full length said."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def shown(value: Any) -> str:
    """``repr(value)`` for a message (:func:`cut`)."""
    return cut(repr(value))


def _parse_override(text: str, origin: str) -> tuple[str, Any]:
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key or any(not part for part in key.split(".")):
        raise ConfigError(f"{origin} {shown(text)}: expected dotted.key=value, e.g. "
                          f"aircraft.Xcg=0.15")
    value = parse_yaml(raw, f"{origin} {shown(text)}") if raw.strip() else raw
    return key, value


def _apply(tree: dict[str, Any], key: str, value: Any, text: str, origin: str = "--set") -> None:
    parts = key.split(".")
    node = tree
    for depth, part in enumerate(parts[:-1]):
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            where = ".".join(parts[: depth + 1])
            raise ConfigError(f"{origin} {text}: {where} is a value, not a section")
        node = child
    node[parts[-1]] = value


def _describe(
    err: Mapping[str, Any],
    tree: Mapping[str, Any],
    sources: Mapping[str, str],
    override_keys: Mapping[str, str],
) -> str:
    loc = tuple(str(part) for part in err["loc"])
    key = ".".join(loc)
    if not loc:  # a check across sections: its message names the keys
        message = str(err["msg"]).removeprefix("Value error, ")
        named = [text for k, text in override_keys.items() if k in message]
        return f"{', '.join(named) or 'config'}: {message}"
    origin = _origin(loc, sources, override_keys)
    if err["type"] == "extra_forbidden":
        allowed = ", ".join(_allowed_keys(loc[:-1])) or "none"
        return f"{origin}: unknown key {key!r} (allowed keys here: {allowed})"
    if err["type"] == "missing":
        return f"{origin}: missing required key {key!r}"
    value = _lookup(tree, loc)
    return f"{origin}: {key} = {shown(value)}: {err['msg']}"


def _origin(loc: tuple[str, ...], sources: Mapping[str, str], overrides: Mapping[str, str]) -> str:
    dotted = ".".join(loc)
    for key, text in overrides.items():
        if dotted == key or dotted.startswith(key + ".") or key.startswith(dotted + "."):
            return text
    if loc and loc[0] in sources:
        return sources[loc[0]]
    return "config"


def _lookup(tree: Mapping[str, Any], loc: tuple[str, ...]) -> Any:
    node: Any = tree
    for part in loc:
        if isinstance(node, Mapping) and part in node:
            node = node[part]
        elif isinstance(node, list | tuple) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        else:
            return "<absent>"
    return node


def _allowed_keys(loc: tuple[str, ...]) -> list[str]:
    model: Any = RigConfig
    for part in loc:
        field = model.model_fields.get(part) if _is_model(model) else None
        if field is None:
            return []
        model = _model_of(field.annotation)
    return sorted(model.model_fields) if _is_model(model) else []


def _is_model(candidate: Any) -> bool:
    return isinstance(candidate, type) and issubclass(candidate, BaseModel)


def _model_of(annotation: Any) -> Any:
    if _is_model(annotation):
        return annotation
    if get_origin(annotation) is not None:
        for arg in get_args(annotation):
            if _is_model(arg):
                return arg
    return None
