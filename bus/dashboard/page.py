"""The dashboard's page: strip charts, the status panel and the set-point controls (Bokeh).

:func:`build_page` fills one Bokeh document per open page from a *feed*: the live node
(:class:`bus.dashboard.node.DashboardNode`) or a recorded run
(:class:`bus.dashboard.replay.RunReplay`).  A feed has ``series`` (the rows,
:class:`bus.dashboard.series.Series`), ``limits`` (command -> ``(low, high)``), ``envelope``
(``telemetry.envelope``), ``live``, ``page_status()`` and, live, ``request_setpoint(V, theta)``.

Live, the page takes the rows it has not seen ``dashboard.update_hz`` times a second and
streams them into its chart source (``ColumnDataSource.stream`` with a rollover of the rows
the feed keeps), so each update sends a few rows, never the whole table; the browser itself
moves the x range with the newest row over the window chosen (10 s, 60 s, the whole run).
A browser that draws slower than that is sent no more than :data:`IN_FLIGHT` updates it has
not drawn yet (it reports the newest row it painted in its ``drawn`` model, which is in
no layout), and none before it reports its document ready: it gets fewer updates of more
rows, never a queue of them that grows.
A recorded run is loaded once, with a time slider that moves the window's end.  The chart
source is named ``rows`` and the status panel ``status`` (what the browser test reads).
"""

from __future__ import annotations

import collections
import html
import math

from bokeh.events import DocumentReady
from bokeh.layouts import column, gridplot, row
from bokeh.models import (
    Button,
    ColumnDataSource,
    CustomJS,
    DataRange1d,
    Div,
    NumericInput,
    RadioButtonGroup,
    Range1d,
    Slider,
    Span,
)
from bokeh.plotting import figure

IN_FLIGHT = 2
"""Updates a live page may have been sent and not drawn yet; then its rows wait."""
DRAWN_JS = """
requestAnimationFrame(() => setTimeout(() => {
  const data = source.data, t = data instanceof Map ? data.get('t') : data['t'];
  drawn.text = String(t && t.length ? t[t.length - 1] : -Infinity);
}, 0));"""
"""Run by the browser when the page is ready and on each change of its rows: in a task after
the frame that drew them (input waiting goes first: the browser runs it before timers), the
newest ``t`` drawn goes into ``drawn`` (which the page's session sees); waiting for the
page to be idle held the next updates back."""
WINDOWS = {"10 s": 10.0, "60 s": 60.0, "whole run": None}
"""The x windows a page offers (``None``: from the oldest row kept)."""
COLUMNS = 3
"""Charts per row."""
MAX_POINTS = 1500
"""Rows a live page holds for the whole-run window (the run thinned to fit): the browser
redraws every chart on each update, at a cost that grows with the rows it holds."""
BLUE, RED, GREEN, PURPLE, ORANGE, BROWN, PINK, GREY = (
    "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#7f7f7f")
CHARTS = (
    ("α blue, θ red [rad]; θ_ref dashed",
     (("alpha", BLUE), ("theta", RED), ("theta_ref", RED)), ()),
    ("airspeed V [ft/s]; V_ref dashed", (("V", BLUE), ("V_ref", BLUE)), ()),
    ("pitch rate q [rad/s]", (("q", BLUE),), ()),
    ("altitude H [ft]", (("H", BLUE),), ()),
    ("elevator blue, flap red: commands − trim [rad]",
     (("elevator", BLUE), ("flap", RED)), ("elevator", "flap")),
    ("throttle command [0..1]", (("throttle", BLUE),), ("throttle",)),
    ("observer error: α − α̂ [rad] blue, q − q̂ [rad/s] red",
     (("alpha_err", BLUE), ("q_err", RED)), ()),
    ("timing [ms]: FC sensor age blue, plant step lateness red",
     (("sensor_age_ms", BLUE), ("plant_late_ms", RED)), ()),
    ("counts so far: overruns, frames lost / rejected (key above)",
     (("plant_overruns", BLUE), ("fc_overruns", RED), ("lost", GREEN), ("rejected", PURPLE),
      ("plant_lost", ORANGE), ("plant_rejected", BROWN), ("fc_lost", PINK),
      ("fc_rejected", GREY)), ()),
)
"""(title, ((column, color), ...), commands whose limits and saturation it shows).  The
titles name the lines (no legends: a legend is re-measured on every redraw); nine charts,
since the browser redraws each on every update."""
KEY = ("measured values and commands solid, set points dashed; dotted: the commands' limits; "
       "black dots: a command on its limit (saturated).<br>Counts so far: deadline overruns of "
       "the plant blue, of the FC red; frames lost / rejected as the dashboard received them "
       "green / purple, as the plant reports them orange / brown, as the FC reports them "
       "pink / grey.")
"""The charts' key (one line under the page's title)."""
SATURATION_COLOR = "black"
STATUS_FIELDS = (("run_id", "run"), ("scenario", "scenario"), ("transport", "transport"),
                 ("mode", "page"), ("sample_time_s", "T in use [s]"),
                 ("critical_T_s", "predicted critical T [s]"), ("verdict", "verdict so far"),
                 ("setpoints", "set points from pages"))


def _plain(renderer) -> None:
    """Draw ``renderer`` with its glyph only: no selection, non-selection or muted variants
    (each is one more glyph view the browser updates on every new row)."""
    renderer.selection_glyph = renderer.nonselection_glyph = renderer.muted_glyph = None


def _charts(source: ColumnDataSource, x_range, limits: dict) -> list:
    """One strip chart per :data:`CHARTS` entry, all on ``source``; on the shared
    ``x_range``, or (``None``) each on its own x range fitted to the rows held."""
    plots = []
    for title, lines, commands in CHARTS:
        plot = figure(title=title, height=200, width=370,
                      x_range=DataRange1d(range_padding=0.0) if x_range is None else x_range,
                      tools="xpan,xwheel_zoom,reset,save", output_backend="canvas")
        plot.title.text_font_size = "8pt"
        plot.xgrid.visible = False
        plot.xaxis.visible = len(plots) >= len(CHARTS) - COLUMNS  # t on the bottom row only
        plot.xaxis.ticker.desired_num_ticks = 5
        plot.yaxis.ticker.desired_num_ticks = 4
        for name, color in lines:
            dash = "dashed" if name.endswith("_ref") else "solid"
            _plain(plot.line("t", name, source=source, color=color, line_dash=dash))
        for limit in sorted({limit for command in commands for limit in limits[command]}):
            plot.add_layout(Span(location=limit, dimension="width", line_dash="dotted",
                                 line_color="black"))
        for command in commands:
            _plain(plot.scatter("t", f"{command}_sat", source=source, color=SATURATION_COLOR,
                                size=4))
        plots.append(plot)
    return plots


def status_html(status: dict) -> str:
    """The status panel's table."""
    cells = []
    for key, label in STATUS_FIELDS:
        value = status.get(key)
        if isinstance(value, float):
            value = f"{value:.4g}"
        elif isinstance(value, dict):
            value = ", ".join(f"{k} {v}" for k, v in value.items())
        cells.append(f"<tr><th style='text-align:left;padding-right:1em'>{label}</th>"
                     f"<td>{html.escape(str(value if value is not None else '—'))}</td></tr>")
    return "<table>" + "".join(cells) + "</table>"


def frames_html(status: dict) -> str:
    """The frame table: received, lost and rejected per frame type."""
    frames = status.get("frames") or {}
    head = "".join(f"<th style='padding:0 0.6em'>{h}</th>" for h in (
        "frame type", "received", "lost", "rejected"))
    body = "".join(
        f"<tr><td>{html.escape(name)}</td>" + "".join(
            f"<td style='text-align:right;padding:0 0.6em'>{frames[name][key]}</td>"
            for key in ("received", "lost", "rejected")) + "</tr>"
        for name in sorted(frames))
    return f"<table><tr>{head}</tr>{body}</table>"


def _controls(feed, message: Div) -> list:
    """The set-point inputs and their button (live), or a note (a recorded run)."""
    if not feed.live:
        return [Div(text="<i>a recorded run: set points are taken on a live rig only</i>")]
    envelope = feed.envelope
    last = feed.series.last() or {}
    inputs = {}
    for name, title, (low, high), digits in (
            ("V_ref", "V_ref [ft/s]", envelope.airspeed_ft_s, 1),
            ("theta_ref", "θ_ref [rad]", envelope.pitch_rad, 4)):
        value = last.get(name)
        inputs[name] = NumericInput(
            title=f"{title}, envelope [{low:g}, {high:g}]", mode="float", name=name,
            value=None if value is None or math.isnan(value) else round(value, digits),
            width=220)
    send = Button(label="send set point", button_type="primary", name="send", width=220)

    def on_send() -> None:
        values = [inputs[name].value for name in ("V_ref", "theta_ref")]
        if any(v is None for v in values):
            ok, text = False, "set point refused: enter both V_ref and θ_ref"
        else:
            ok, text = feed.request_setpoint(*values)
        color = "green" if ok else SATURATION_COLOR
        message.text = f"<span style='color:{color}'>{html.escape(text)}</span>"

    send.on_click(on_send)
    return [inputs["V_ref"], inputs["theta_ref"], send]


def _x_range(feed, window: RadioButtonGroup):
    """The charts' x range: live, none shared (each chart fits its own to the rows the page
    holds: no range update crosses the socket, and a new row redraws each chart once, where a
    shared range redrew every chart again for each chart's new extent); recorded, one fixed
    range the slider moves."""
    if feed.live:  # each chart fits its own x range to the window's rows (build_page)
        return None, None
    rows = feed.series.since(0)[0]["t"]
    first, last = (rows[0], rows[-1]) if rows else (0.0, 1.0)
    x_range = Range1d(max(first, last - WINDOWS[window.labels[0]]), max(last, first + 1e-3))
    slider = Slider(start=first, end=max(last, first + 1e-3), value=last,
                    step=max(1e-3, (last - first) / 1000), title="time [s]", width=1130,
                    name="time")

    def place(_attr, _old, _new) -> None:
        width = WINDOWS[window.labels[window.active]]
        end = slider.value
        start = first if width is None else max(first, end - width)
        x_range.start, x_range.end = start, max(end, start + 1e-3)

    slider.on_change("value", place)
    window.on_change("active", place)
    return x_range, slider


def build_page(doc, feed, update_hz: float = 12.0, sample_hz: float = 25.0) -> None:
    """Fill the Bokeh document ``doc`` of one open page from ``feed`` (see the module)."""
    found = feed.page_status()
    source = ColumnDataSource({name: [] for name in feed.series.since(0)[0]}, name="rows")
    status = Div(text=status_html(found), name="status", width=390)
    frames = Div(text=frames_html(found), name="frames", width=390)
    message = Div(text="", name="setpoint_message", width=390)
    window = RadioButtonGroup(labels=list(WINDOWS), active=0, name="window")
    x_range, slider = _x_range(feed, window)
    state = {"cursor": 0, "ticks": 0, "stride": 1, "next": 0}
    in_flight: collections.deque[float] = collections.deque()  # newest t of each update sent
    # the newest t the browser drew: in the document (CustomJS args), in no layout (BokehJS
    # lays the whole page out again whenever a laid-out Div changes)
    drawn = Div(text="", name="drawn")
    painted = CustomJS(args={"source": source, "drawn": drawn}, code=DRAWN_JS)
    source.js_on_change("streaming", painted)
    source.js_on_change("data", painted)
    doc.js_on_event(DocumentReady, painted)

    def width() -> float | None:
        return WINDOWS[window.labels[window.active]] if feed.live else None

    def refill() -> None:
        """The window's rows afresh: its last rows, or (live) the whole run thinned to at
        most :data:`MAX_POINTS` rows (what the browser redraws on every update stays
        bounded)."""
        rows, state["cursor"] = feed.series.since(0)
        count = len(rows["t"])
        stride = 1
        if width() is not None:
            rows = {k: v[-round(width() * sample_hz):] for k, v in rows.items()}
        elif feed.live:
            stride = max(1, math.ceil(count / MAX_POINTS))
            rows = {k: v[::stride] for k, v in rows.items()}
        first = state["cursor"] - count  # the index of the oldest row kept
        state["stride"], state["next"] = stride, first + math.ceil(count / stride) * stride
        source.data = rows

    def stream(rows: dict, rollover: int | None = None) -> None:
        source.stream(rows, rollover=rollover)
        in_flight.append(rows["t"][-1])

    def behind() -> bool:
        """The browser is not ready yet, or has not drawn :data:`IN_FLIGHT` of the updates it
        was sent."""
        try:
            newest = float(drawn.text)
        except ValueError:  # not ready yet (it reports once its document is): the rows wait
            return True
        while in_flight and in_flight[0] <= newest:
            in_flight.popleft()
        return len(in_flight) >= IN_FLIGHT

    def send_new_rows() -> None:
        start = state["cursor"]
        new, state["cursor"] = feed.series.since(start)
        if new["t"] and width() is not None:
            stream(new, rollover=round(width() * sample_hz))
        elif new["t"]:  # the whole run: every stride-th row
            stride, offset = state["stride"], max(0, state["next"] - start)
            picked = {k: v[offset::stride] for k, v in new.items()}
            state["next"] += len(picked["t"]) * stride
            if picked["t"]:
                stream(picked)
            if len(source.data["t"]) > 2 * MAX_POINTS:
                refill()

    def update() -> None:
        if not behind():  # else the rows wait for the next update
            send_new_rows()
        state["ticks"] += 1
        if state["ticks"] % max(1, round(update_hz / 2)) == 0:  # the panel: twice a second
            found = feed.page_status()
            status.text = status_html(found)
            frames.text = frames_html(found)

    window.on_change("active", lambda _attr, _old, _new: refill())
    refill()
    header = Div(text=f"<h2 style='margin:4px 0'>hilrig — "
                      f"{'live loop' if feed.live else 'recorded run'}</h2>"
                      f"<span style='font-size:9pt'>{KEY}</span>", width=1500)
    side = column(status, Div(text="<b>set point</b>"), *_controls(feed, message), message,
                  Div(text="<b>window</b>"), window, Div(text="<b>frames</b>"), frames, width=400)
    charts = gridplot(_charts(source, x_range, feed.limits), ncols=COLUMNS, width=370,
                      height=200, toolbar_location="right")
    main = column(*([slider] if slider is not None else []), charts)
    doc.title = f"hilrig {found.get('run_id', '')}"
    doc.add_root(column(header, row(side, main)))
    if feed.live:
        doc.add_periodic_callback(update, 1000.0 / update_hz)
