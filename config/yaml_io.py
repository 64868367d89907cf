"""Reading the rig's YAML: every float notation, and duplicate keys refused.

PyYAML implements YAML 1.1, whose float needs a dot and a signed exponent: ``5e-3``, ``1E6``
and ``1.0e5`` are strings there, so ``--set aircraft.rho=5e-3`` would be refused as "not a
number".  :class:`RigYamlLoader` reads every notation Python's ``float()`` reads (``5e-3``,
``.5``, ``1.``, ``1_000.5``, ``.inf``, ``.nan``); integers stay integers.  A mapping that
names a key twice is refused with the line of both (YAML says keys are unique; PyYAML keeps
the last one silently).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Any

import yaml

from config.errors import ConfigError

_FLOAT = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?\.[0-9][0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
    re.X,
)


class DuplicateKeyError(yaml.MarkedYAMLError):
    """A mapping names ``key`` twice (lines are 1-based)."""

    def __init__(self, key: Any, line: int, first_line: int, mark) -> None:
        super().__init__(problem=f"duplicate key {key!r}", problem_mark=mark)
        self.key, self.line, self.first_line = key, line, first_line


class RigYamlLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` with every float notation and duplicate mapping keys refused."""

    def construct_mapping(self, node, deep=False):  # noqa: D102 - see the class
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            line = key_node.start_mark.line + 1
            try:
                first = seen.setdefault(key, line)
            except TypeError:  # an unhashable key: SafeConstructor reports it
                continue
            if first != line:
                raise DuplicateKeyError(key, line, first, key_node.start_mark)
        return super().construct_mapping(node, deep)


RigYamlLoader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))


def parse_yaml(text: str, source: str) -> Any:
    """Parse one YAML document; a problem is a :class:`ConfigError` naming ``source``.

    Parameters
    ----------
    text : str
        The document.
    source : str
        What to call it in messages: a file path or ``--set key=value``.
    """
    try:
        return yaml.load(text, Loader=RigYamlLoader)  # noqa: S506 - a SafeLoader subclass
    except DuplicateKeyError as exc:
        raise ConfigError(
            f"{source}, line {exc.line}: duplicate key {exc.key!r} (first given at line "
            f"{exc.first_line}); each key may appear once in a mapping"
        ) from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{source}: not valid YAML: {exc}") from None
    except ValueError:  # int() of more digits than Python converts
        raise ConfigError(f"{source}: a number of more digits than a setting takes (at most "
                          f"{sys.get_int_max_str_digits()} digits)") from None


def read_yaml(path: str | Path) -> Any:
    """Parse the YAML file ``path`` (see :func:`parse_yaml`)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read: {exc.strerror}") from None
    return parse_yaml(text, str(path))
