"""The typed config loader: defaults, overrides, and clear refusals."""

from __future__ import annotations

import shutil

import pytest

from config import ConfigError, load_config
from config.loader import DEFAULT_CONFIG_DIR
from tests.rig_cli import run_rig


def test_defaults_hold_the_errata_resolutions(cfg):
    a = cfg.aircraft
    assert a.Ne == 2
    assert a.Cph == pytest.approx(-0.0009)
    assert a.Cpnt == pytest.approx(-0.0165)
    assert a.Cmcl == pytest.approx(-0.0529 + 0.2 / 5.0)
    assert a.g == pytest.approx(32.174)
    assert cfg.flight_condition.V == pytest.approx(190.66)


def test_dotted_override_is_applied_and_validated():
    assert load_config(overrides=["aircraft.Xcg=0.15"]).aircraft.Xcg == pytest.approx(0.15)
    assert load_config(
        overrides=["aircraft.limits.throttle=[0.1, 0.9]"]
    ).aircraft.limits.throttle == (0.1, 0.9)


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        ("aircraft.rho=-0.002", "aircraft.rho = -0.002: Input should be greater than 0"),
        ("flight_condition.V=0", "flight_condition.V = 0: Input should be greater than 0"),
        ("aircraft.W=-5", "aircraft.W = -5: Input should be greater than 0"),
        ("aircraft.Xcg=forward", "aircraft.Xcg = 'forward': Input should be a valid number"),
    ],
)
def test_impossible_or_mistyped_value_is_refused_naming_key_value_and_range(override, expected):
    with pytest.raises(ConfigError) as err:
        load_config(overrides=[override])
    assert f"--set {override}" in str(err.value)
    assert expected in str(err.value)


def test_unknown_key_is_refused_naming_the_file_and_allowed_keys(tmp_path):
    directory = tmp_path / "config"
    shutil.copytree(
        DEFAULT_CONFIG_DIR, directory, ignore=shutil.ignore_patterns("*.py", "__pycache__")
    )
    path = directory / "aircraft.yaml"
    path.write_text(path.read_text().replace("  Cl0: 0.0765", "  Cl0: 0.0765\n  Clzero: 0.1"))
    with pytest.raises(ConfigError) as err:
        load_config(directory)
    message = str(err.value)
    assert str(path) in message
    assert "unknown key 'aircraft.Clzero'" in message
    assert "Cl0" in message  # the allowed keys are listed


def test_bad_value_in_a_file_names_the_file(tmp_path):
    directory = tmp_path / "config"
    shutil.copytree(
        DEFAULT_CONFIG_DIR, directory, ignore=shutil.ignore_patterns("*.py", "__pycache__")
    )
    path = directory / "aircraft.yaml"
    path.write_text(path.read_text().replace("rho: 0.004842", "rho: 0.0"))
    with pytest.raises(ConfigError) as err:
        load_config(directory)
    assert f"{path}: aircraft.rho = 0.0: Input should be greater than 0" in str(err.value)


def test_malformed_override_is_refused():
    with pytest.raises(ConfigError, match="expected dotted.key=value"):
        load_config(overrides=["aircraft.Xcg"])


def test_cli_reports_config_error_without_traceback():
    result = run_rig("trim", "--set", "aircraft.rho=-1", check=False)
    assert result.returncode == 2
    assert "aircraft.rho = -1: Input should be greater than 0" in result.stderr
    assert "Traceback" not in result.stderr
