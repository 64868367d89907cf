"""Campaign engine: every run of a plan on the offline harness, locally or on a Dask cluster.

Each run is one call of :func:`run_one` (the in-process harness: the same plant step and law
step as the rig) with the plan's values applied as config overrides.  Runs go to a Dask
distributed cluster: a ``LocalCluster`` of worker processes by default (both cores), or the
scheduler at ``--scheduler tcp://HOST:PORT`` (workers need only the installed package).  The
same task function runs either way, so a cluster's table equals the local one bit for bit.

Every finished run is appended to ``results.jsonl`` in the campaign directory as it arrives;
a restarted campaign reads it back and runs only what is missing.  ``campaign.json`` holds
the campaign's fingerprint, so a directory is never resumed with another plan
(:mod:`scripts.campaign.campaign_directory`).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import logging
import math
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from bus.runtime.signals import Interrupted, StopSignals
from config.errors import ConfigError, HilrigError
from config.full_config import RigConfig
from config.scenario_catalog import Scenario
from config.verdicts import Verdict
from scripts.campaign.campaign_directory import (
    FINGERPRINT_FILE,
    RESULTS_FILE,
    ResultStore,
    claim_directory,
    lock_directory,
)
from scripts.campaign.campaign_plan import FIGURES, NOISE_PREFIX, CampaignSpec, Plan, theta_column
from scripts.campaign.campaign_table import table_columns, write_table

TABLE_FILE = "runs.csv"
#: Record interval of the continuous loop [s] (the sampled loop records every sample).
CONTINUOUS_RECORD_S = 0.01
#: Tasks kept submitted per worker thread: enough to keep every worker busy, few enough that
#: a 10^4-run campaign does not sit on the scheduler at once.
IN_FLIGHT_PER_WORKER = 8
#: Quantities only the sampled loop has (the continuous reference has no converters, no T).
SAMPLED_ONLY = ("bus.", "controller.law.", NOISE_PREFIX)


@dataclass(frozen=True)
class CampaignContext:
    """What every run of a campaign shares (sent once to each worker).

    Attributes
    ----------
    cfg : RigConfig
        Base config with ``--set`` and the campaign's ``overrides`` applied.
    scenario : Scenario
        The catalog scenario every run starts from.
    duration_s : float
        Simulated time per run [s].
    loop : {"sampled", "continuous"}
        The rig's sampled law (:func:`scripts.offline.harness.simulate`) or the continuous
        controller (:func:`scripts.offline.harness.simulate_continuous`, the form eqs. 4.1/4.2
        linearize).
    quantize : bool
        A/D and D/A converters on (sampled loop only).
    probe_times_s : tuple of float
        Times of the ``theta_dev_at_<t>_s`` figures [s].
    seed : int
        Campaign seed; run ``k``'s noise generator is seeded from ``(seed, k)``.
    """

    cfg: RigConfig
    scenario: Scenario
    duration_s: float
    loop: str
    quantize: bool
    probe_times_s: tuple[float, ...]
    seed: int


def make_context(
    spec: CampaignSpec,
    cfg: RigConfig,
    scenario: Scenario,
    duration_s: float | None,
    seed: int,
    path: Path,
) -> CampaignContext:
    """The shared context; refuses quantities the chosen loop does not have."""
    if spec.loop == "continuous":
        for name in spec.dispersions:
            if name.startswith(SAMPLED_ONLY):
                raise ConfigError(
                    f"{path}: campaign.dispersions.{name}: the continuous loop has no sampling, "
                    "converters or sensor noise; use loop: sampled"
                )
    return CampaignContext(
        cfg=cfg, scenario=scenario, duration_s=float(duration_s or spec.duration_s
                                                     or scenario.duration_s),
        loop=spec.loop, quantize=spec.quantize,
        probe_times_s=tuple(spec.theta_probe_times_s), seed=seed,
    )  # fmt: skip


def noise_seed(seed: int, index: int) -> int:
    """The noise generator's seed of run ``index`` (independent of where it runs)."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def run_case(
    context: CampaignContext, names: tuple[str, ...], values: tuple[float, ...]
) -> tuple[Scenario, dict[str, float]]:
    """The scenario with the run's overrides, and its sensor noise.

    ``aircraft.*`` shifts the plant only (the controller keeps its nominal design, as the
    thesis's parameter studies do); ``bus.*`` and ``controller.*`` change both sides.
    """
    scenario = context.scenario
    plant, both, noise = list(scenario.plant_overrides), list(scenario.overrides), {}
    for name, value in zip(names, values, strict=True):
        if name.startswith(NOISE_PREFIX):
            noise[name.removeprefix(NOISE_PREFIX)] = float(value)
        elif name.startswith("aircraft."):
            plant.append(f"{name}={float(value)!r}")
        elif name == "bus.converter_bits":
            both.append(f"{name}={int(value)}")
        else:
            both.append(f"{name}={float(value)!r}")
    case = scenario.model_copy(update={"plant_overrides": plant, "overrides": both})
    return case, noise


def run_one(
    context: CampaignContext, index: int, names: tuple[str, ...], values: tuple[float, ...]
) -> dict:
    """One campaign run: its inputs and figures of merit, as one table row.

    A run whose overrides the config refuses, or whose trim or design fails, gets the verdict
    ``failed`` and the error as its reason (the campaign goes on).
    """
    from scripts.offline.harness import simulate, simulate_continuous

    seed = noise_seed(context.seed, index)
    row: dict = {"run": index, **dict(zip(names, map(float, values), strict=True)),
                 "noise_seed": seed}  # fmt: skip
    try:
        case, noise = run_case(context, names, values)
        if context.loop == "continuous":
            trajectory = simulate_continuous(
                context.cfg, case, context.duration_s, record_every_s=CONTINUOUS_RECORD_S
            )
        else:
            trajectory = simulate(
                context.cfg, case, context.duration_s, sensor_noise=noise, seed=seed,
                quantize=context.quantize,
            )  # fmt: skip
        summary = trajectory.summary(context.cfg)
    except HilrigError as exc:
        return {**row, **{f: math.nan for f in FIGURES}, "verdict": Verdict.FAILED.value,
                **{theta_column(t): math.nan for t in context.probe_times_s},
                "reason": f"{type(exc).__name__}: {exc}".replace("\n", " ")}  # fmt: skip
    theta = trajectory.truth[:, 2] - trajectory.trim_x[2]
    end = trajectory.t[-1] if len(trajectory.t) else -1.0
    return {
        **row,
        "verdict": summary.verdict,
        "settling_time_s": _number(summary.settling_time_s),
        "overshoot_V_ft_s": summary.overshoot["V_ft_s"],
        "overshoot_theta_rad": summary.overshoot["theta_rad"],
        "peak_elevator": summary.peak_control_deviation["elevator"],
        "peak_flap": summary.peak_control_deviation["flap"],
        "peak_throttle": summary.peak_control_deviation["throttle"],
        "saturation_time_s": summary.saturation_time_s,
        "growth_rate_per_s": _number(summary.growth_rate_per_s),
        **{
            theta_column(t): float(np.interp(t, trajectory.t, theta)) if t <= end else math.nan
            for t in context.probe_times_s
        },
        "reason": summary.reason,
    }


def _number(value: float | None) -> float:
    return math.nan if value is None else float(value)


def fingerprint(spec: CampaignSpec, plan: Plan, context: CampaignContext) -> str:
    """SHA-256 of everything that decides the table: file, plan, config, scenario, duration."""
    digest = hashlib.sha256()
    for part in (
        spec.model_dump_json(), context.cfg.model_dump_json(), context.scenario.model_dump_json(),
        json.dumps([plan.names, context.duration_s, context.seed]),
    ):  # fmt: skip
        digest.update(part.encode())
    digest.update(np.ascontiguousarray(plan.values, dtype=float).tobytes())
    return digest.hexdigest()


class CampaignInterrupted(Interrupted):
    """A stop signal ended a campaign; the finished runs are kept in its directory."""

    def __init__(self, signal_name: str, directory: Path, finished: int, runs: int) -> None:
        super().__init__(signal_name)
        self.directory, self.finished, self.runs = directory, finished, runs

    def __str__(self) -> str:
        return (f"interrupted by {self.signal_name}; {self.finished} of {self.runs} runs "
                f"finished, kept in {self.directory} (the same --run-dir resumes)")


@contextmanager
def dask_client(scheduler: str | None, workers: int):
    """A Dask client: on ``scheduler`` if given, else on a local cluster of worker processes."""
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except OSError as exc:
            raise ConfigError(f"--scheduler {scheduler}: cannot connect: {exc}") from None
        with client:
            yield client
        return
    with LocalCluster(
        n_workers=max(1, int(workers)), threads_per_worker=1, processes=True,
        host="127.0.0.1", dashboard_address=None, silence_logs=logging.CRITICAL,
        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},  # health/metrics port: any free
    ) as cluster, Client(cluster) as client:  # fmt: skip
        yield client


def execute(
    plan: Plan,
    context: CampaignContext,
    directory: Path,
    scheduler: str | None = None,
    workers: int = 2,
    progress: bool = True,
) -> tuple[list[dict], dict]:
    """Run every run of ``plan`` not yet in ``directory``'s store.

    Returns
    -------
    (rows, execution)
        Every run's row sorted by index; ``resumed_runs`` (done before this start),
        ``executed_runs``, ``startup_s`` (cluster start or connection, context sent) and
        ``compute_s`` (first submission to last result).
    """

    from distributed import as_completed

    store = ResultStore(directory)
    done = store.load()
    resumed = len(done)
    todo = [k for k in range(plan.runs) if k not in done]
    bar = tqdm(total=plan.runs, initial=plan.runs - len(todo), desc="campaign", unit="run",
               disable=not progress, leave=False)  # fmt: skip
    started = time.perf_counter()
    startup = compute = 0.0
    if todo:
        with dask_client(scheduler, workers) as client, store.appender() as append:
            shared = client.scatter(context, broadcast=True)
            startup = time.perf_counter() - started
            pending = iter(todo)

            def submit(k: int):
                values = tuple(map(float, plan.values[k]))
                return client.submit(run_one, shared, k, plan.names, values, pure=False)

            window = IN_FLIGHT_PER_WORKER * max(1, sum(client.nthreads().values()))
            queue = as_completed([submit(k) for k in itertools.islice(pending, window)])
            for future in queue:
                row = future.result()
                future.release()
                with StopSignals() as held:  # a row is written whole
                    append(row)
                    done[row["run"]] = row
                held.check()
                bar.update(1)
                following = next(pending, None)
                if following is not None:
                    queue.add(submit(following))
            compute = time.perf_counter() - started - startup
    bar.close()
    execution = {"resumed_runs": resumed, "executed_runs": len(todo), "startup_s": startup,
                 "compute_s": compute,
                 "runs_per_s": len(todo) / compute if compute > 0 else None}  # fmt: skip
    return [done[k] for k in range(plan.runs)], execution


def run_campaign(
    file: str | Path,
    config_dir: str | Path | None = None,
    overrides: tuple[str, ...] = (),
    runs: int | None = None,
    duration_s: float | None = None,
    seed: int | None = None,
    run_dir: str | Path | None = None,
    scheduler: str | None = None,
    workers: int = 2,
    progress: bool = True,
    loop: str | None = None,
) -> dict:
    """Load, plan, run (or resume), tabulate, summarize and plot one campaign.

    Parameters
    ----------
    file : path or str
        Campaign file, or the name of an example in ``config/campaigns``.
    overrides : tuple of str
        ``--set`` overrides, applied after the file's own ``overrides``.
    runs, duration_s, seed : optional
        Replace the file's ``runs``, ``duration_s`` and ``seed``.
    run_dir : path, optional
        Campaign directory (default ``runs/<time>-campaign-<name>``); an existing one with
        the same campaign is resumed.
    scheduler : str, optional
        ``tcp://HOST:PORT`` of a Dask scheduler (default: a local cluster of ``workers``).
    loop : {"sampled", "continuous"}, optional
        Replace the file's ``loop``.

    Returns
    -------
    dict
        The ``summary.json`` document, plus ``run_dir``.
    """

    from config import load_config
    from config.scenario_catalog import load_scenario
    from scripts.campaign.campaign_plan import build_plan, load_campaign, resolve_campaign_path
    from scripts.campaign.campaign_results import (
        nominal_values,
        numeric_figures,
        summarize,
        write_plots,
    )
    from scripts.run_directory import new_run_dir, write_config, write_json

    path = resolve_campaign_path(str(file), config_dir)
    spec = load_campaign(path)
    if loop is not None:
        spec = spec.model_copy(update={"loop": loop})
    try:
        load_config(config_dir, spec.overrides)
        scenario = load_scenario(spec.scenario, config_dir)
    except ConfigError as exc:
        raise ConfigError(f"{path}: campaign.overrides / campaign.scenario: {exc}") from None
    cfg = load_config(config_dir, [*spec.overrides, *overrides])
    plan = build_plan(spec, cfg.simulation.plant_step_s, runs, seed)
    context = make_context(spec, cfg, scenario, duration_s, plan.seed, path)
    directory = new_run_dir(f"campaign-{spec.name}", explicit=run_dir)
    lock = lock_directory(directory)  # noqa: F841 - held until this campaign returns
    claim_directory(directory, fingerprint(spec, plan, context),
                    {"file": str(path), "runs": plan.runs, "seed": plan.seed})  # fmt: skip
    write_config(directory, cfg, {"scenario": scenario.model_dump(), "campaign": spec.model_dump()})
    started = time.perf_counter()
    try:
        rows, execution = execute(plan, context, directory, scheduler, workers, progress)
    except KeyboardInterrupt as exc:  # the finished runs are in the store: mark the stop
        name = getattr(exc, "signal_name", "SIGINT")
        finished = len(ResultStore(directory).load())
        write_json(directory / "summary.json", {
            "campaign": spec.name, "file": str(path), "interrupted": True, "signal": name,
            "runs": plan.runs, "finished_runs": finished, "files": [RESULTS_FILE]})
        raise CampaignInterrupted(name, directory, finished, plan.runs) from None
    wall = time.perf_counter() - started
    columns = table_columns(plan, context.probe_times_s)
    write_table(directory / TABLE_FILE, rows, columns)
    figures = [f for f in (spec.figures or numeric_figures(columns)) if f != "verdict"]
    summary = summarize(rows, plan, figures, nominal_values(cfg, plan.names))
    files = write_plots(directory, rows, plan, figures, summary)
    document = {
        "campaign": spec.name, "file": str(path), "scenario": scenario.name, "loop": spec.loop,
        "quantize": spec.quantize, "sampling": plan.sampling, "seed": plan.seed,
        "base_samples": plan.base_samples, "duration_s": context.duration_s,
        "inputs": list(plan.names),
        "execution": {"scheduler": scheduler or f"local cluster, {workers} processes",
                      "wall_s": wall, **execution},
        **summary,
        "files": [TABLE_FILE, RESULTS_FILE, FINGERPRINT_FILE, "summary.json", *files],
    }  # fmt: skip
    write_json(directory / "summary.json", document)
    return {**document, "run_dir": str(directory)}
