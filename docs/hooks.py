"""MkDocs hook: the reference and results pages, generated from the code at build time.

A page asks for a generated block with an HTML comment on a line of its own::

    <!-- generate: frames -->
    <!-- generate: result cpu_latency -->

and :func:`on_page_markdown` replaces it with the Markdown of :data:`GENERATORS` ``[name]``
(called with the word after the name, if any).  A number the prose quotes from the code is
an inline comment naming the constant, with an optional format specification::

    at most <!-- value: bus.telemetry.intake.DATAGRAMS_PER_TICK --> datagrams per tick
    <!-- value: scripts.offline.harness.MAX_SAMPLES , --> samples

which :func:`render` replaces with the constant's value (a dict entry by its key: ``...
FLOOR_MARGIN.p99_ratio``), so the page cannot drift from the code.  A figure of a committed
benchmark is quoted the same way from its JSON (``bench/results/<file>.json``, a list item by
its index)::

    <!-- result: rt_windows machine.rt_throttle.sched_rt_runtime_us -->
Every figure these blocks show is read from the catalog, the pydantic schemas, the record
writers' column definitions, the run-ending module, the argparse parser, the sampled-data
analysis or the benchmark JSON committed under ``bench/results/``; nothing is typed here but
the meaning of each record column (:data:`COLUMN_MEANINGS`, checked complete by
:func:`undescribed_columns`).
"""

from __future__ import annotations

import argparse
import json
import re
import types
import typing
from collections.abc import Callable, Iterator
from pathlib import Path

import annotated_types
from numpydoc.docscrape import ClassDoc
from pydantic import BaseModel

ROOT = Path(__file__).resolve().parents[1]
RESULTS_DIR = ROOT / "bench" / "results"
MARKER = re.compile(r"^<!-- generate: ([a-z_]+)(?: ([\w.-]+))? -->$", re.MULTILINE)
VALUE = re.compile(r"<!-- value: ([A-Za-z_][\w.]*)(?: ([^>]*?))? -->")
RESULT = re.compile(r"<!-- result: ([\w-]+) ([\w.]+)(?: ([^>]*?))? -->")


# -- frames and signals --------------------------------------------------------------------
def frames_page() -> str:
    """Every frame and signal of the default catalog (``rig bus dbc`` exports the same)."""
    from bus.catalog import COUNTER_BITS, CRC_BITS, HEADER_BITS, RUN_TAG_BITS, Catalog

    catalog = Catalog.from_config()
    lines = [
        f"Header of every frame: CRC-8 in bits 0..{CRC_BITS - 1}, alive counter "
        f"({COUNTER_BITS} bits) in bits {CRC_BITS}..{CRC_BITS + COUNTER_BITS - 1}, run tag "
        f"({RUN_TAG_BITS} bits) in bits {CRC_BITS + COUNTER_BITS}..{HEADER_BITS - 1}; the "
        f"payload starts at bit {HEADER_BITS}. Physical value = raw × scale + offset.",
        "",
        "| frame | id | bytes | signal | start | bits | scale (LSB) | offset | minimum | "
        "maximum | unit | meaning |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for frame in catalog.frames.values():
        first = True
        for s in frame.signals:
            head = (f"`{frame.name}` | 0x{frame.frame_id:03X} | {frame.length}" if first
                    else " | | ")
            lines.append(f"| {head} | `{s.name}` | {s.start} | {s.bits} | {s.scale:.6g} | "
                         f"{s.offset:.6g} | {s.minimum:.6g} | {s.maximum:.6g} | "
                         f"{s.unit or '—'} | {s.comment} |")
            first = False
    lines += ["", "What each frame is for:", ""]
    lines += [f"- `{f.name}`: {f.comment}" for f in catalog.frames.values()]
    return "\n".join(lines)


# -- configuration keys --------------------------------------------------------------------
UNIT_SUFFIXES = {"_per_s": "1/s", "_ft_s": "ft/s", "_rad_s": "rad/s", "_rad": "rad", "_ft": "ft",
                 "_ms": "ms", "_s": "s", "_hz": "Hz", "_deg": "deg", "_mb": "MB", "_m": "m"}
"""Units read off a key's name (the project's convention: units live in names)."""
_BRACKET_UNIT = re.compile(r"\[(-|[A-Za-z1][^\],]*)\]")
_BOUNDS = ((annotated_types.Gt, ">", "gt"), (annotated_types.Ge, "≥", "ge"),
           (annotated_types.Lt, "<", "lt"), (annotated_types.Le, "≤", "le"),
           (annotated_types.MinLen, "length ≥", "min_length"),
           (annotated_types.MaxLen, "length ≤", "max_length"))


def _attribute_docs(model: type[BaseModel]) -> dict[str, str]:
    """Field descriptions from a section's numpydoc ``Attributes`` (``a, b : type`` too)."""
    described: dict[str, str] = {}
    for param in ClassDoc(model, config={"show_class_members": False})["Attributes"]:
        text = " ".join(" ".join(param.desc).split())
        for name in param.name.split(","):
            described[name.strip()] = text
    return described


_YAML_KEY = re.compile(r"^(\s*)([A-Za-z_][\w]*):[^#]*?(?:#\s*(.*))?$")


def yaml_comments(directory: Path | None = None) -> dict[str, str]:
    """``dotted.key -> comment`` of every commented key in the shipped config YAML files."""
    from config import DEFAULT_CONFIG_DIR

    comments: dict[str, str] = {}
    for path in sorted(Path(directory or DEFAULT_CONFIG_DIR).glob("*.yaml")):
        stack: list[tuple[int, str]] = []
        for line in path.read_text().splitlines():
            match = _YAML_KEY.match(line)
            if not match:
                continue
            indent, key, comment = len(match.group(1)), match.group(2), match.group(3)
            while stack and stack[-1][0] >= indent:
                stack.pop()
            stack.append((indent, key))
            if comment:
                comments[".".join(k for _, k in stack)] = comment.strip()
    return comments


def _constraints(annotation: object, metadata: list) -> tuple[str, list[str]]:
    """A readable type and the allowed range of one field's annotation."""
    allowed = []
    for item in metadata:
        for kind, symbol, attr in _BOUNDS:
            if isinstance(item, kind):
                allowed.append(f"{symbol} {getattr(item, attr)}")
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin is typing.Annotated:
        inner, more = _constraints(args[0], list(args[1:]))
        return inner, allowed + more
    if origin is typing.Literal:
        return type(args[0]).__name__, allowed + ["one of " + ", ".join(f"`{a}`" for a in args)]
    if origin in (typing.Union, types.UnionType):
        parts = [_constraints(a, []) for a in args]
        names = [p[0] for p in parts]
        return " or ".join(names), allowed + [c for p in parts for c in p[1]]
    if origin in (list, tuple, dict):
        parts = [_constraints(a, []) for a in args if a is not Ellipsis]
        inner = ", ".join(p[0] for p in parts)
        return f"{origin.__name__}[{inner}]", allowed + [
            f"each {c}" for p in parts for c in p[1]]
    if annotation is type(None):
        return "null", allowed
    return getattr(annotation, "__name__", str(annotation)), allowed


def _section_model(annotation: object) -> type[BaseModel] | None:
    """The config section class a field holds, if it holds one (``X`` or ``X | None``)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in typing.get_args(annotation):
        found = _section_model(arg)
        if found is not None:
            return found
    return None


def _unit(name: str, description: str) -> str:
    bracket = _BRACKET_UNIT.search(description)
    if bracket:
        return bracket.group(1)
    return next((u for suffix, u in UNIT_SUFFIXES.items() if name.endswith(suffix)), "")


def _default(value: object) -> str:
    if isinstance(value, BaseModel):
        value = value.model_dump(mode="json")
    text = json.dumps(value, default=str)
    return f"`{text}`" if len(text) <= 60 else f"`{text[:57]}...`"


def config_rows(model: type[BaseModel], values: BaseModel, prefix: str,
                comments: dict[str, str]) -> Iterator[tuple]:
    """``(key, type, unit, default, allowed, meaning)`` of every leaf setting, depth first.

    A key's meaning is its section's numpydoc ``Attributes`` entry, else its comment in the
    shipped YAML file, else its section's own summary line."""
    docs = _attribute_docs(model)
    summary = (model.__doc__ or "").strip().split("\n")[0]
    for name, field in model.model_fields.items():
        key = f"{prefix}{name}"
        value = getattr(values, name)
        section = _section_model(field.annotation)
        if section is not None and isinstance(value, BaseModel):
            yield from config_rows(type(value), value, key + ".", comments)
            continue
        kind, allowed = _constraints(field.annotation, list(field.metadata))
        meaning = docs.get(name) or comments.get(key) or comments.get(prefix.rstrip(".")) or summary
        unit = _unit(name, meaning)
        meaning = re.sub(r"^\[[^\]]*\]\s*", "", meaning) if meaning.startswith("[") else meaning
        yield key, kind, unit, _default(value), "; ".join(allowed), meaning


def config_page() -> str:
    """Every key of the configuration with its type, unit, default and allowed range."""
    from config import load_config
    from config.full_config import RigConfig

    resolved, comments = load_config(), yaml_comments()
    lines = []
    for section, field in RigConfig.model_fields.items():
        model = _section_model(field.annotation)
        lines += [f"## `{section}`", "", (model.__doc__ or "").strip().split("\n\n")[0], "",
                  "| key | type | unit | default | allowed | meaning |",
                  "|---|---|---|---|---|---|"]
        for row in config_rows(model, getattr(resolved, section), section + ".", comments):
            cells = [f"`{row[0]}`", *(c.replace("|", "\\|") for c in row[1:])]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


# -- the fault spec ----------------------------------------------------------------------------
def faults_page() -> str:
    """What ``--faults`` accepts: each key, its meaning, default and range (``bus.fault_spec``),
    and the limits of the injection (``bus.faults``)."""
    from bus import fault_spec, faults

    docs = _attribute_docs(fault_spec.FaultSpec)
    default = fault_spec.FaultSpec()
    allowed = {**{k: f"0 .. {fault_spec.MAX_RATE:g}" for k in fault_spec.RATE_KEYS},
               "burst": f"1 .. {fault_spec.MAX_BURST}",
               **{k: f"0 .. {fault_spec.MAX_DELAY_S * 1e3:g} ms" for k in fault_spec.TIME_KEYS}}
    lines = ["| key | meaning | default | allowed |", "|---|---|---|---|"]
    for key in fault_spec.KEYS:
        lines.append(f"| `{key}` | {docs.get(key, '')} | {getattr(default, key):g} | "
                     f"{allowed[key]} |")
    lines += ["", f"A frame held back for reordering goes after the next frame of its type, or "
              f"after {faults.REORDER_HOLD_S * 1e3:g} ms; a run of frames of one type that do "
              f"not reach the receiver in their place ends after {faults.MAX_UNSEEN} "
              f"(`bus.faults.MAX_UNSEEN`)."]
    return "\n".join(lines)


# -- run-directory records -------------------------------------------------------------------
COLUMN_MEANINGS = {
    "t": "simulated time [s]",
    "alpha": "angle of attack α [rad]", "V": "airspeed [ft/s]", "theta": "pitch angle θ [rad]",
    "q": "pitch rate [rad/s]", "H": "altitude [ft]",
    "elevator_dev": "elevator applied, deviation from trim [rad]",
    "flap_dev": "flap applied, deviation from trim [rad]",
    "throttle": "throttle, absolute (0..1)",
    "k": "step (truth.csv) or sample (fc.csv, setpoints.csv, controls_rx.csv) index",
    "lateness_s": "start of the step minus its deadline [s] (real time only)",
    "overrun": "deadlines already missed when the loop came to wait for this one",
    "mono_s": "CLOCK_MONOTONIC time of the row [s]",
    "counter": "the frame's 4-bit alive counter",
    "rx_mono_s": "arrival of the controls frame [s, monotonic]",
    "applied_mono_s": "start of the plant step that applied it [s, monotonic]",
    "elevator_rad": "elevator command, deviation from trim, after the D/A [rad]",
    "flap_rad": "flap command, deviation from trim, after the D/A [rad]",
    "V_meas": "measured airspeed after the A/D [ft/s]",
    "theta_meas": "measured pitch angle after the A/D [rad]",
    "H_meas": "measured altitude after the A/D [ft]",
    "alpha_meas": "measured α (full-state runs; else nan) [rad]",
    "q_meas": "measured q (full-state runs; else nan) [rad/s]",
    "alpha_hat": "the observer's estimate α̂ [rad]", "q_hat": "the observer's estimate q̂ [rad/s]",
    "x6": "integrator ∫(V − V_ref) dt (scaled units)", "x7": "integrator ∫(θ − θ_ref) dt",
    "saturated": "channels clipped by the law's limits (`;`-separated)",
    "sample_mono_s": "start of the sample [s, monotonic]",
    "jitter_s": "start of the sample minus its deadline t0 + kT [s]",
    "sensor_age_s": "age of the newest sensor frame at the sample [s]",
    "stale": "the sensor frame was older than rig.sensor_stale_periods",
    "sent_mono_s": "when the controls frame was sent [s, monotonic]",
    "skipped": "samples skipped before this one after a stall",
    "seq": "the clock exchange's number (12 bits, wraps)",
    "t1_mono_s": "the flight computer sent the clock request [s, its monotonic clock]",
    "t2_mono_s": "the plant took the request [s, the plant's monotonic clock]",
    "t3_mono_s": "the plant sent its answer [s, the plant's monotonic clock]",
    "t4_mono_s": "the answer arrived [s, the flight computer's monotonic clock]",
    "offset_s": "((t2 − t1) + (t3 − t4)) / 2: the plant's clock minus the flight computer's [s]",
    "round_trip_s": "(t4 − t1) − (t3 − t2): the exchange's time on the wire [s]",
    "V_ref": "airspeed set point [ft/s]", "theta_ref": "pitch set point [rad]",
    "accepted": "the set point was taken (1) or refused (0)",
    "reason": "why a set point was refused (empty when accepted)",
    "kind": "what happened (start, watchdog, stale, samples_skipped, end, ...)",
    "detail": "one line about it (an end reads `<verdict>: <reason>`)",
}
"""The meaning of each record column; the names themselves come from the writers."""


def record_columns() -> dict[str, tuple[str, tuple[str, ...]]]:
    """``file -> (writer, columns)`` of the CSV records a ``rig up`` run directory holds."""
    from bus.runtime.node_base import EVENT_COLUMNS
    from flight_computer.clock_client import CLOCK_COLUMNS
    from flight_computer.node import FC_COLUMNS
    from flight_computer.setpoint_intake import SETPOINT_COLUMNS
    from plant_sim.node import RX_COLUMNS, TRUTH_RECORD_COLUMNS

    return {
        "truth.csv": ("plant_sim.node.TRUTH_RECORD_COLUMNS", TRUTH_RECORD_COLUMNS),
        "controls_rx.csv": ("plant_sim.node.RX_COLUMNS", RX_COLUMNS),
        "fc.csv": ("flight_computer.node.FC_COLUMNS", FC_COLUMNS),
        "setpoints.csv": ("flight_computer.setpoint_intake.SETPOINT_COLUMNS", SETPOINT_COLUMNS),
        "clock.csv": ("flight_computer.clock_client.CLOCK_COLUMNS", CLOCK_COLUMNS),
        "plant_events.csv, fc_events.csv, rig_events.csv, telemetry_events.csv, "
        "dashboard_events.csv":
            ("bus.runtime.node_base.EVENT_COLUMNS", EVENT_COLUMNS),
    }


def undescribed_columns() -> set[str]:
    """Record columns that :data:`COLUMN_MEANINGS` does not describe (should be none)."""
    return {c for _, cols in record_columns().values() for c in cols} - set(COLUMN_MEANINGS)


def run_directory_page() -> str:
    """Every CSV record of a run directory, column by column."""
    lines = []
    for name, (writer, columns) in record_columns().items():
        lines += [f"### {name}", "", f"Columns as written (`{writer}`):", "",
                  "| column | meaning |", "|---|---|"]
        lines += [f"| `{c}` | {COLUMN_MEANINGS.get(c, '')} |" for c in columns]
        lines.append("")
    return "\n".join(lines)


# -- verdicts and exit codes -----------------------------------------------------------------
_VERDICT_BULLET = re.compile(
    r"^\* ((?:``\w+``(?: / )?)+) \(exit code (\d+)[^)]*\): (.*?)(?=^\* |\n\n|\Z)",
    re.MULTILINE | re.DOTALL)


def verdict_meanings() -> dict[str, str]:
    """``verdict -> when`` from the bullets of :mod:`scripts.rig.run_ending`'s docstring."""
    from scripts.rig import run_ending

    found = {}
    for match in _VERDICT_BULLET.finditer(run_ending.__doc__ or ""):
        when = " ".join(match.group(3).split()).rstrip(";.")
        when = re.sub(r":\w+:`~?([^`]+)`", r"`\1`", when).replace("``", "`")
        for verdict in re.findall(r"``(\w+)``", match.group(1)):
            found[verdict] = when
    return found


_VERDICT_ROW = re.compile(r"^(\w+) +\d+ +(.+)$", re.MULTILINE)


def verdict_table_meanings() -> dict[str, str]:
    """``verdict -> meaning`` from the table of :mod:`config.verdicts`' docstring."""
    from config import verdicts

    return {verdict: re.sub(r":\w+:`~?([^`]+)`", r"`\1`", meaning).replace("``", "`")
            for verdict, meaning in _VERDICT_ROW.findall(verdicts.__doc__ or "")}


def exit_codes_page() -> str:
    """The exit code of every verdict (:class:`config.verdicts.Verdict`), with when a run
    gets it: the run-ending module's account where it has one, else the verdicts' table."""
    from config.verdicts import EXIT_REFUSED, RESPONSE, Verdict

    meanings = {**verdict_table_meanings(), **verdict_meanings()}
    rows = [(", ".join(f"`{v}`" for v in RESPONSE), RESPONSE[0].exit_code,
             "the run reached its end: the verdict of its response")]
    rows += [(f"`{v}`", v.exit_code, meanings.get(v, "")) for v in Verdict if v not in RESPONSE]
    rows.append(("—", EXIT_REFUSED,
                 "refused arguments or configuration (nothing ran, no run directory)"))
    lines = ["| verdict | exit code | when |", "|---|---|---|"]
    lines += [f"| {verdict} | {code} | {when} |" for verdict, code, when in sorted(
        rows, key=lambda row: row[1])]
    return "\n".join(lines)


# -- the rig command -------------------------------------------------------------------------
def cli_page() -> str:
    """Every ``rig`` subcommand's ``--help``, from the argparse parser the command builds."""
    from scripts.cli.main import build_parser

    parser = build_parser()
    sections = [f"## `rig`\n\n```text\n{_help(parser)}```\n"]
    for name, sub in _subcommands(parser):
        sections.append(f"## `rig {name}`\n\n```text\n{_help(sub)}```\n")
    return "\n".join(sections)


def _subcommands(parser: argparse.ArgumentParser, prefix: str = "") -> Iterator[tuple]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield prefix + name, sub
                yield from _subcommands(sub, prefix + name + " ")


def _help(parser: argparse.ArgumentParser) -> str:
    import os

    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "100"
    try:
        return parser.format_help()
    finally:
        if old is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = old


# -- computed results --------------------------------------------------------------------------
PREDICT_CASES = {
    "observer, zoh, τ = 0 (default)": [],
    "observer, tustin": ["controller.law.observer_discretization=tustin"],
    "observer, zoh, τ = 0.01 s": ["controller.law.computation_delay_s=0.01"],
    "observer, tustin, τ = 0.01 s": ["controller.law.observer_discretization=tustin",
                                     "controller.law.computation_delay_s=0.01"],
    "observer, euler": ["controller.law.observer_discretization=euler"],
    "one whole sample of delay": ["controller.law.delay_one_sample=true"],
    "full state": ["controller.law.measurement=full_state", "controller.analysis.T_max=1.0"],
}
"""Configurations whose predicted critical T the docs show (``rig predict --set ...``)."""


def predict_page() -> str:
    """``rig predict`` of each :data:`PREDICT_CASES` configuration, computed now."""
    from config import load_config
    from flight_computer.analysis import predict_critical_T

    lines = ["| configuration | command | predicted critical T [s] |", "|---|---|---|"]
    for label, sets in PREDICT_CASES.items():
        result = predict_critical_T(load_config(overrides=sets))
        critical = result["critical_T"]
        command = "rig predict" + "".join(f" --set {s}" for s in sets)
        shown = "none in range" if critical is None else f"{critical:.4f}"
        lines.append(f"| {label} | `{command}` | {shown} |")
    return "\n".join(lines)


def scenarios_page() -> str:
    """Every catalog scenario's response, simulated now as ``rig scenario NAME`` does."""
    from config import load_config
    from config.scenario_catalog import list_scenarios
    from scripts.offline.harness import simulate

    cfg = load_config()
    lines = ["| scenario | figures | verdict | settling [s] | overshoot V [ft/s] / θ [rad] | "
             "peak Δδe / Δδf / Δδt | saturated [s] |", "|---|---|---|---|---|---|---|"]
    for scenario in list_scenarios():
        r = simulate(cfg, scenario).summary(cfg)
        settle = "—" if r.settling_time_s is None else f"{r.settling_time_s:.2f}"
        peaks = " / ".join(f"{v:.3f}" for v in r.peak_control_deviation.values())
        lines.append(f"| `{scenario.name}` | {scenario.figures} | {r.verdict} | {settle} | "
                     f"{r.overshoot['V_ft_s']:.2f} / {r.overshoot['theta_rad']:.3f} | "
                     f"{peaks} | {r.saturation_time_s:.2f} |")
    return "\n".join(lines)


def _figures() -> dict:
    """The document ``rig figures`` wrote beside the docs' figures."""
    from scripts.campaign.figures import FIGURES_JSON

    return json.loads((ROOT / "docs" / "figures" / FIGURES_JSON).read_text())


def _seconds(value: float | None) -> str:
    return "none in range" if value is None else f"{value:.4f} s"


def sweep_figure_page() -> str:
    """The sweep figure and its critical T, as ``rig figures`` last wrote them."""
    doc = _figures()
    sweep = doc["sweep"]
    return (f"![sweep](../figures/sweep.png)\n\nMeasured critical T "
            f"**{_seconds(sweep['critical_T_measured'])}** (bracket {sweep['bracket']}), "
            f"predicted **{_seconds(sweep['critical_T_predicted'])}**, "
            f"{sweep['configuration']['duration_s']:g} s per point "
            f"(`{doc['command']}`, {doc['created']}).")


def campaign_figure_page() -> str:
    """The campaign plots and verdict counts, as ``rig figures`` last wrote them."""
    doc = _figures()
    c = doc["campaign"]
    rows = ["| verdict | runs | P | 95 % interval |", "|---|---|---|---|"]
    for verdict, v in c["verdicts"].items():
        low, high = v["ci95"]
        rows.append(f"| {verdict} | {v['count']} | {v['probability']:.3f} | "
                    f"[{low:.3f}, {high:.3f}] |")
    return "\n".join([
        f"`{c['campaign']}`: {c['runs']} runs ({c['sampling']}, seed {c['seed']}), scenario "
        f"{c['scenario']}, {c['duration_s']:g} s each (`{doc['command']}`, {doc['created']}):",
        "", *rows, "", "![campaign verdict map](../figures/campaign_verdicts.png)", "",
        "![campaign scatter](../figures/campaign_scatter.png)"])


DATE_KEYS, HOST_KEYS = ("date", "date_utc"), ("host", "machine")
"""Where a benchmark JSON says when and on which machine it ran (``bench.results_file``
writes ``date``/``host``; ``bench_rt_windows`` its own ``date_utc``/``machine``)."""


def result_section(path: Path) -> list[str]:
    """One committed benchmark JSON: when, on which host, by which command, its goals and
    every figure, read from the file itself."""
    from scripts.cli.cmd_bench import goals_met

    figures = json.loads(path.read_text())
    date = next((figures.pop(k) for k in DATE_KEYS if k in figures), "not recorded")
    host = next((figures.pop(k) for k in HOST_KEYS if k in figures), {})
    command = figures.pop("command", "")
    out = [f"## {figures.pop('benchmark', path.stem)}", "",
           f"- file: `bench/results/{path.name}`", f"- date: {date}",
           f"- command: `{command or 'not recorded'}`",
           "- host: " + (", ".join(f"{k} {v}" for k, v in _flatten(host)) or "not recorded"),
           ""]
    goals = goals_met(figures)
    if goals:
        out += ["Goals: " + ", ".join(f"`{g}` {'met' if ok else 'not met'}"
                                      for g, ok in goals.items()), ""]
    rounds = figures.pop("per_round", None)
    if rounds:
        out += windows_table(rounds)
    for key in [k for k, v in figures.items() if _is_records(v)]:
        out += [f"`{key}`:", "", *records_table(figures.pop(key))]
    out += ["| figure | value |", "|---|---|"]
    out += [f"| `{k}` | {v} |" for k, v in _flatten(figures)]
    out.append("")
    return out


def _is_records(value: object) -> bool:
    """Whether ``value`` is a list of objects (a benchmark's runs, windows, rounds)."""
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def _cell(value: object) -> str:
    """A JSON value as a table cell: floats to four significant digits."""
    text = f"{value:.4g}" if isinstance(value, float) else json.dumps(value)
    return text.replace("|", "\\|")


def records_table(records: list[dict]) -> list[str]:
    """One row per record, one column per figure that differs between them; the figures
    they share are listed once above the table."""
    flat = [dict(_flatten_raw(record)) for record in records]
    columns = list(dict.fromkeys(k for row in flat for k in row))
    shared = [k for k in columns
              if len(flat) > 1 and len({repr(row.get(k)) for row in flat}) == 1]
    varying = [k for k in columns if k not in shared]
    out = []
    if shared:
        out += ["All: " + ", ".join(f"`{k}` {_cell(flat[0].get(k))}" for k in shared), ""]
    out += ["| " + " | ".join(f"`{k}`" for k in varying) + " |",
            "|" + "---|" * len(varying)]
    out += ["| " + " | ".join(_cell(row.get(k)) for k in varying) + " |" for row in flat]
    return out + [""]


def _flatten_raw(value: object, prefix: str = "") -> Iterator[tuple[str, object]]:
    """``dotted key -> value`` of nested objects, the values as they are."""
    if isinstance(value, dict):
        for key, item in value.items():
            yield from _flatten_raw(item, f"{prefix}{key}.")
    else:
        yield prefix.rstrip("."), value


def _stall_counts(stalls: dict) -> str:
    """``cause count, ...`` of one window's stalls (per node for a rig window)."""
    if stalls and all(isinstance(v, dict) for v in stalls.values()):
        parts = [f"{role}: {_stall_counts(counts)}" for role, counts in stalls.items()
                 if any(counts.values())]
        return "; ".join(parts) or "none"
    return ", ".join(f"{cause} {n}" for cause, n in (stalls or {}).items() if n) or "none"


def windows_table(rounds: list[dict]) -> list[str]:
    """``bench_rt_windows``' rounds, one row per window: overruns, lateness, stalls, whether
    the rig window stayed within the bare one's margin."""
    lines = ["| round | window | overruns | p99 [ms] | p99.9 [ms] | max [ms] | stalls | "
             "within the bare window's margin |", "|---|---|---|---|---|---|---|---|"]
    for item in rounds:
        for window in ("bare_fifo", "rig_fifo", "bare_normal", "rig_normal"):
            w = item.get(window)
            if not w:
                continue
            met = item.get(f"met_{window.split('_')[1]}", {}).get("met")
            shown = "" if window.startswith("bare") else ("yes" if met else "no")
            lines.append(
                f"| {item['round']} | {window.replace('_', ' ')} | {w['overruns']} "
                f"({w['overrun_fraction']:.3%}) | {w['p99_s'] * 1e3:.3f} | "
                f"{w['p999_s'] * 1e3:.3f} | {w['max_s'] * 1e3:.3f} | "
                f"{_stall_counts(w.get('stalls'))} | {shown} |")
    return lines + [""]


def benchmarks_page() -> str:
    """Every ``bench/bench_*.py``: what it measures (its docstring's first paragraph), whether
    ``rig bench`` runs it, and where its committed result is."""
    import ast

    from scripts.cli.cmd_bench import ON_REQUEST, discover

    lines = ["| benchmark | measures | run by | committed result |", "|---|---|---|---|"]
    for script in discover([p.stem for p in sorted((ROOT / "bench").glob("bench_*.py"))]):
        name = script.stem.removeprefix("bench_")
        doc = ast.get_docstring(ast.parse(script.read_text())) or ""
        said = " ".join(doc.split("\n\n")[0].split()).replace("``", "`")
        run_by = f"`rig bench --only {name}`" if name in ON_REQUEST else "`rig bench`"
        result = (f"[{name}.json](../results/index.md#{name})"
                  if (RESULTS_DIR / f"{name}.json").is_file() else "—")
        lines.append(f"| `python -m bench.{script.stem}` | {said} | {run_by} | {result} |")
    return "\n".join(lines)


def results_page() -> str:
    """Each committed benchmark JSON (``bench/results/*.json``), one section each."""
    files = sorted(RESULTS_DIR.glob("*.json"))
    if not files:
        return "No benchmark results are committed yet."
    return "\n".join(line for path in files for line in result_section(path))


def one_result_page(name: str | None = None) -> str:
    """``bench/results/<name>.json`` as on the results page, or how to make it when it is
    not committed (yet)."""
    if not name:
        raise KeyError("docs: `generate: result` needs a file name, e.g. `result rt_windows`")
    path = RESULTS_DIR / f"{name}.json"
    if not path.is_file():
        return (f"`bench/results/{name}.json` is not committed yet; "
                f"`python -m bench.bench_{name} --output bench/results/{name}.json` writes it.")
    lines = result_section(path)
    lines[0] = "#" + lines[0]  # a subsection of the page that quotes it
    return "\n".join(lines)


def _flatten(value: object, prefix: str = "") -> Iterator[tuple[str, str]]:
    if isinstance(value, dict):
        for key, item in value.items():
            yield from _flatten(item, f"{prefix}{key}.")
    elif isinstance(value, list) and len(value) > 12:
        yield prefix.rstrip("."), f"{len(value)} values (see the JSON)"
    elif isinstance(value, list) and any(isinstance(item, dict) for item in value):
        for index, item in enumerate(value):
            yield from _flatten(item, f"{prefix}{index}.")
    else:
        text = json.dumps(value).replace("|", "\\|")
        yield prefix.rstrip("."), text if len(text) <= 120 else text[:117] + "..."


def changelog_page() -> str:
    """The repository's ``CHANGELOG.md``, as the site's changelog page."""
    return (ROOT / "CHANGELOG.md").read_text()


GENERATORS: dict[str, Callable[..., str]] = {
    "frames": frames_page, "config": config_page, "run_directory": run_directory_page,
    "exit_codes": exit_codes_page, "faults": faults_page, "cli": cli_page, "predict": predict_page,
    "scenarios": scenarios_page, "results": results_page, "sweep_figure": sweep_figure_page,
    "campaign_figure": campaign_figure_page, "changelog": changelog_page,
    "result": one_result_page, "benchmarks": benchmarks_page,
}
"""The blocks a page can ask for."""


def code_value(path: str) -> object:
    """The value ``module.NAME`` (or ``module.NAME.key`` of a dict) names, imported now."""
    import importlib

    parts = path.split(".")
    for cut in range(len(parts) - 1, 0, -1):
        try:
            value = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for name in parts[cut:]:
            value = value[name] if isinstance(value, dict) else getattr(value, name)
        return value
    raise KeyError(f"docs: no module in value {path!r}")


def result_value(name: str, path: str) -> object:
    """The figure at ``path`` (dotted keys, list indices) of ``bench/results/<name>.json``."""
    file = RESULTS_DIR / f"{name}.json"
    if not file.is_file():
        raise KeyError(f"docs: no committed result bench/results/{file.name}")
    value = json.loads(file.read_text())
    for key in path.split("."):
        value = value[int(key)] if isinstance(value, list) else value[key]
    return value


def render(markdown: str) -> str:
    """``markdown`` with every ``<!-- generate: NAME [ARG] -->`` marker replaced by its block
    and every ``<!-- value: PATH [FORMAT] -->`` by the value it names."""

    def block(match: re.Match) -> str:
        name, argument = match.group(1), match.group(2)
        if name not in GENERATORS:
            raise KeyError(f"docs: no generated block {name!r}; known: {sorted(GENERATORS)}")
        return GENERATORS[name](argument) if argument else GENERATORS[name]()

    def value(match: re.Match) -> str:
        try:
            found = code_value(match.group(1))
        except (AttributeError, KeyError) as exc:
            raise KeyError(f"docs: value {match.group(1)!r} is not in the code: {exc}") from exc
        return format(found, match.group(2) or "")

    def result(match: re.Match) -> str:
        return format(result_value(match.group(1), match.group(2)), match.group(3) or "")

    return RESULT.sub(result, VALUE.sub(value, MARKER.sub(block, markdown)))


def on_page_markdown(markdown: str, page, config, files) -> str:  # noqa: ARG001
    """MkDocs event: fill the generated blocks of a page."""
    return render(markdown)
