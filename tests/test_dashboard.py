"""The live dashboard without a browser: its rows, its record tail, its set points, a lockstep
``rig up --dashboard`` and ``rig dashboard`` on the run it leaves (tests/test_dashboard_browser.py
opens the page in a real browser on a real-time rig)."""

from __future__ import annotations

import json
import math
import urllib.request

import pytest

from bus.dashboard.records_tail import ColumnTail
from bus.dashboard.series import COLUMNS, Series
from bus.ports import free_port
from bus.runtime.records import read_csv
from tests.rig_cli import run_rig, start_rig


def test_rows_roll_off_and_a_late_reader_starts_at_the_oldest_kept():
    series = Series(max_rows=20)
    for i in range(50):
        series.append({"t": float(i), "V": 200.0 + i})
    rows, cursor = series.since(0)
    assert cursor == 50 and rows["t"][-1] == 49.0 and 20 <= len(rows["t"]) <= 22
    assert math.isnan(rows["alpha"][0]) and set(rows) == set(COLUMNS)
    series.append({"t": 50.0})
    new, cursor = series.since(cursor)
    assert new["t"] == [50.0] and cursor == 51


def test_the_record_tail_reads_complete_lines_only(tmp_path):
    path = tmp_path / "truth.csv"
    tail = ColumnTail(path, "lateness_s")
    assert tail.take() == []  # no file yet
    path.write_text("t,lateness_s\n0.0,1e-05\n0.001,2e-0")
    assert tail.take() == [1e-05]
    with path.open("a") as handle:
        handle.write("5\n0.002,nan\n")
    taken = tail.take()
    assert taken[0] == 2e-05 and math.isnan(taken[1])
    tail.close()
    (tmp_path / "bad.csv").write_text("t,x\n1,2\n")
    with pytest.raises(ValueError, match="no column 'lateness_s'"):
        ColumnTail(tmp_path / "bad.csv", "lateness_s").take()


def test_a_page_set_point_is_checked_as_the_ground_stations(tmp_path):
    """Refused before the flight computer was heard and outside telemetry.envelope (the
    reason names the signal and the range); accepted, it is queued as the frame quantizes it."""
    from bus.dashboard.node import DashboardNode
    from config import load_config
    from config.scenario_catalog import load_scenario

    cfg = load_config(None, [f"dashboard.port={free_port()}"])
    node = DashboardNode(cfg, tmp_path, load_scenario("perturbation"))
    try:
        ok, why = node.request_setpoint(180.0, 0.0)
        assert not ok and "flight computer not heard" in why
        node.values.update(V_ref=190.0, theta_ref=0.0)  # as an fc_state frame leaves them
        ok, why = node.request_setpoint(300.0, 0.0)
        assert not ok and why == "airspeed_ft_s 300 outside [150, 230] (telemetry.envelope)"
        ok, why = node.request_setpoint(180.0, 0.25)
        assert not ok and "pitch_rad 0.25 outside [-0.1, 0.1]" in why
        ok, text = node.request_setpoint(181.03, 0.0123)
        lsb = node.catalog.signal("setpoint", "airspeed_ft_s").lsb
        assert ok and abs(node.outbox.commanded["airspeed_ft_s"] - 181.03) <= lsb / 2
        assert node.setpoints == {"accepted": 1, "refused": 3}
    finally:
        node.server.stop()
        node.close()


def test_a_port_in_use_is_refused_naming_the_setting(tmp_path):
    import socket

    from bus.dashboard.node import DashboardNode
    from config import load_config
    from config.errors import ConfigError
    from config.scenario_catalog import load_scenario

    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        cfg = load_config(None, [f"dashboard.port={port}"])
        with pytest.raises(ConfigError, match=f"dashboard.port {port} on 127.0.0.1: cannot "
                                              f"serve the page .*choose another"):
            DashboardNode(cfg, tmp_path, load_scenario("perturbation"))


@pytest.fixture(scope="module")
def lockstep_run(tmp_path_factory):
    """``rig up --lockstep --dashboard``: its run directory, the dashboard's port, the
    summary."""
    run_dir, port = tmp_path_factory.mktemp("dash") / "run", free_port()
    done = run_rig("up", "--lockstep", "--dashboard", "--port", str(port), "--duration", "6",
                   "--free-ports", "--quiet", "--json", "--run-dir", str(run_dir), timeout=300)
    return run_dir, port, json.loads(done.stdout)


def test_lockstep_rig_with_the_dashboard_then_its_recorded_run(lockstep_run):
    """``rig up --lockstep --dashboard``: the dashboard saw the bus (rows, its bus log) and
    the summary names it; ``rig dashboard --run-dir`` then serves the recorded run, whose
    rows are the records resampled."""
    run_dir, port, summary = lockstep_run
    assert summary["dashboard"]["url"] == f"http://127.0.0.1:{port}/"
    status = json.loads((run_dir / "dashboard_status.json").read_text())
    assert status["final"] and status["frames"]["sensors"]["received"] > 0
    assert (run_dir / "bus_dashboard.log").stat().st_size > 0

    from bus.dashboard.replay import RunReplay
    from config.scenario_catalog import load_scenario
    from scripts.run_directory import read_run_config

    cfg, run = read_run_config(run_dir)
    replay = RunReplay(run_dir, cfg, load_scenario(run["scenario"]), run["mode"])
    rows, _ = replay.series.since(0)
    truth = read_csv(run_dir / "truth.csv")
    assert rows["t"][0] == truth["t"][0] and abs(rows["t"][-1] - truth["t"][-1]) < 0.04
    i = len(rows["t"]) // 2
    k = int((truth["t"] <= rows["t"][i]).sum()) - 1
    assert rows["V"][i] == truth["V"][k] and rows["H"][i] == truth["H"][k]

    view = start_rig("dashboard", "--run-dir", str(run_dir), "--port", str(port),
                     "--duration", "60", "--json")
    try:
        from tests.browser_page import wait_served

        wait_served(f"http://127.0.0.1:{port}/", 120)
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as page:
            assert b"bokeh" in page.read().lower()
    finally:
        view.terminate()
        out, err = view.communicate(timeout=60)
    assert json.loads(out)["mode"] == "recorded", err


def test_the_page_of_a_recorded_run_has_every_chart_and_a_slider(lockstep_run):
    """``build_page`` on the recorded lockstep run: the named source holds the resampled
    rows, one chart per entry, a time slider, the status panel with the run's verdict, no
    set-point inputs; moving the slider moves the window."""
    from bokeh.document import Document
    from bokeh.models import NumericInput, Range1d, Slider
    from bokeh.plotting import figure

    from bus.dashboard.page import CHARTS, build_page
    from bus.dashboard.replay import RunReplay
    from config.scenario_catalog import load_scenario
    from scripts.run_directory import read_run_config

    run_dir, _, summary = lockstep_run
    cfg, run = read_run_config(run_dir)
    replay = RunReplay(run_dir, cfg, load_scenario(run["scenario"]), run["mode"])
    doc = Document()
    build_page(doc, replay)
    rows = doc.get_model_by_name("rows")
    assert len(rows.data["t"]) == replay.series.count > 140
    assert len(list(doc.select({"type": figure}))) == len(CHARTS)
    assert not list(doc.select({"type": NumericInput}))
    status = doc.get_model_by_name("status").text
    assert summary["verdict"] in status and run["scenario"] in status
    slider = doc.get_model_by_name("time")
    assert isinstance(slider, Slider) and slider.value == rows.data["t"][-1]
    x_range = next(iter(doc.select({"type": Range1d})))
    slider.value = 2.0
    assert (x_range.start, x_range.end) == (rows.data["t"][0], 2.0)


class _LiveRows:
    """The live feed of a page (what :func:`bus.dashboard.page.build_page` reads), its rows
    appended by the test."""

    live = True

    def __init__(self) -> None:
        from config import load_config

        self.series = Series(max_rows=1000)
        self.limits = {"elevator": (-0.3, 0.3), "flap": (-0.2, 0.2), "throttle": (0.0, 1.0)}
        self.envelope = load_config().telemetry.envelope

    def page_status(self) -> dict:
        return {}

    def request_setpoint(self, V_ref, theta_ref):  # noqa: N803
        return False, "not here"


def test_a_page_that_draws_slower_than_the_updates_gets_fewer_not_a_queue():
    """A live page is sent at most IN_FLIGHT updates it has not drawn (the browser reports
    the newest row it painted in the ``drawn`` model); the rows meanwhile wait and come in
    one update once it has drawn: none is lost, none is queued for a slow browser."""
    from bokeh.document import Document

    from bus.dashboard.page import IN_FLIGHT, build_page

    feed = _LiveRows()
    doc = Document()
    build_page(doc, feed)
    (callback,) = [c.callback for c in doc.session_callbacks]
    rows, drawn = doc.get_model_by_name("rows"), doc.get_model_by_name("drawn")
    drawn.text = "-Infinity"  # the page is ready and has drawn no row
    streamed = []
    for k in range(IN_FLIGHT + 3):
        feed.series.append({"t": 0.04 * k, "V": 200.0 + k})
        before = len(rows.data["t"])
        callback()
        streamed.append(len(rows.data["t"]) - before)
    assert streamed == [1] * IN_FLIGHT + [0, 0, 0]  # not drawn: nothing more is sent
    drawn.text = str(rows.data["t"][0])  # it drew the first update: one more may go
    callback()
    assert rows.data["t"] == [0.04 * k for k in range(IN_FLIGHT + 3)]  # the rows waited
    assert rows.data["V"][-1] == 200.0 + IN_FLIGHT + 2
    feed.series.append({"t": 1.0})
    callback()
    assert rows.data["t"][-1] != 1.0  # two updates not drawn again


def test_a_page_not_ready_yet_is_sent_no_update_and_then_every_row_in_one():
    """Until the browser says its document is ready (``drawn`` reported), a page is sent no
    update (a browser still laying out the page took every queued update in turn, a minute
    before it showed one); the rows wait and come in the first update after."""
    from bokeh.document import Document

    from bus.dashboard.page import build_page

    feed = _LiveRows()
    doc = Document()
    build_page(doc, feed)
    (callback,) = [c.callback for c in doc.session_callbacks]
    rows, drawn = doc.get_model_by_name("rows"), doc.get_model_by_name("drawn")
    for k in range(5):
        feed.series.append({"t": 0.04 * k, "V": 200.0 + k})
        callback()
    assert rows.data["t"] == []  # not ready: nothing sent
    drawn.text = "-Infinity"  # ready, no row drawn
    callback()
    assert rows.data["t"] == [0.04 * k for k in range(5)]
    assert rows.data["V"][-1] == 204.0


def test_what_the_browser_reports_on_each_draw_is_in_no_layout():
    """The ``drawn`` model the browser writes after every update it painted is in the page's
    document (its session reads it) but in none of its layouts: a layout's Div that changes
    makes BokehJS lay the whole page out again, nine charts included, on every update."""
    from bokeh.document import Document
    from bokeh.models import LayoutDOM

    from bus.dashboard.page import build_page

    doc = Document()
    build_page(doc, _LiveRows())
    drawn = doc.get_model_by_name("drawn")
    assert drawn is not None  # found by name: in the document
    laid_out, stack = [], list(doc.roots)
    while stack:  # the layouts' children: a row's, a column's, a grid's (model, row, col)
        model = stack.pop()
        laid_out.append(model)
        children = getattr(model, "children", None) or []
        stack += [c[0] if isinstance(c, tuple) else c for c in children]
    assert all(isinstance(model, LayoutDOM) for model in laid_out)
    assert doc.get_model_by_name("status") in laid_out  # the walk reaches the panel's Divs
    assert drawn not in laid_out
