"""``--config`` given a file instead of a directory says so."""

from __future__ import annotations

from tests.rig_cli import REPO, run_rig


def test_config_given_a_file_says_a_directory_is_expected():
    path = REPO / "config" / "bus.yaml"
    result = run_rig("trim", "--config", str(path), check=False, timeout=120)
    assert result.returncode == 2
    message = result.stderr.strip()
    assert len(message.splitlines()) == 1 and "Traceback" not in message, message
    assert str(path) in message and "is a file" in message and "directory" in message, message
