"""A benchmark's ``--output``: the printed JSON, stamped with date, host and command."""

from __future__ import annotations

import json

import pytest

from bench.results_file import host, publish


def test_the_file_holds_what_was_printed_with_date_host_and_command(tmp_path, capsys):
    out = tmp_path / "results" / "bus.json"
    publish({"benchmark": "bus", "ratio": 1.2}, host(), "bench.bench_bus",
            ["--output", str(out)], str(out))
    printed = json.loads(capsys.readouterr().out)
    assert json.loads(out.read_text()) == printed
    assert printed["benchmark"] == "bus" and printed["ratio"] == 1.2
    assert printed["command"] == f"python -m bench.bench_bus --output {out}"
    assert printed["date"].endswith("Z") and printed["host"]["cpus"] >= 1
    assert "load_average_1min" in printed["host"] and "load_average_1min_end" in printed["host"]


def test_an_unwritable_output_is_one_line_naming_it_and_the_figures_are_printed(tmp_path,
                                                                                  capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(SystemExit) as exit_info:
        publish({"benchmark": "bus"}, host(), "bench.bench_bus", [], str(blocker / "bus.json"))
    message = str(exit_info.value)
    assert message.startswith(f"--output {blocker / 'bus.json'}: cannot be written")
    assert "\n" not in message
    assert json.loads(capsys.readouterr().out)["benchmark"] == "bus"
