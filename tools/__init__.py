"""Development and CI tools (not installed: ``pyproject.toml`` installs only the product)."""
