"""Configuration: the YAML files of this directory, their typed sections and the validated loader.

Data, types and the loader only.  ``config.errors`` (the base of the exception hierarchy)
imports nothing of hilrig; the rest may import ``config.errors`` and nothing else of hilrig.
"""

from config.errors import ConfigError, HilrigError
from config.loader import DEFAULT_CONFIG_DIR, load_config

__all__ = ["ConfigError", "HilrigError", "DEFAULT_CONFIG_DIR", "load_config"]
