"""Configuration: YAML files of this directory and their typed, validated loader."""

from config.errors import ConfigError, HilrigError
from config.loader import DEFAULT_CONFIG_DIR, load_config

__all__ = ["ConfigError", "HilrigError", "DEFAULT_CONFIG_DIR", "load_config"]
