"""The sample-time sweep: find the instability on the rig and compare it with ``rig predict``.

For each sample time T the probe scenario runs (in lockstep in this process by default) and
the dominant growth rate of the recorded response is estimated
(:func:`scripts.offline.metrics.growth_rate`, up to the first control saturation).  Points are
classified stable / marginal / unstable; the first stable-to-unstable bracket of the grid is
then narrowed (k-section with one point per worker per round) to the requested tolerance.
Every T, the refinement's included, is a whole multiple of ``simulation.plant_step_s``
(:func:`config.full_config.check_sample_time`), so the bracket's resolution is one plant step.
A point whose run fails (a node process that died, records missing) is kept with the verdict
``failed`` and its cause in ``note``; the sweep goes on without it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np
from tqdm import tqdm

from bus.runtime.signals import StopSignals
from config.errors import ConfigError, HilrigError
from config.full_config import RigConfig, check_sample_time
from config.loader import with_setting
from config.scenario_catalog import Scenario
from config.verdicts import Verdict
from flight_computer.analysis import closed_loop_matrix, configuration, predict_critical_T
from flight_computer.factory import build_law
from scripts.offline.harness import simulate
from scripts.offline.metrics import GROWTH_STATES, growth_rate
from scripts.offline.parallel import process_pool

SAMPLE_TIME_KEY = "controller.law.sample_time_s"
#: Closed-loop modes slower than this [1/s] (the integral action, the altitude) are what the
#: differenced growth fit suppresses; the predicted rate it compares with leaves them out too.
SLOW_MODE_RATE = 0.1


@dataclass(frozen=True)
class SweepPoint:
    """One sample time: measured and predicted growth [1/s] and the verdict."""

    T: float
    growth_rate: float | None
    verdict: str
    predicted_growth_rate: float
    predicted_spectral_radius: float
    predicted_frequency_hz: float
    first_saturation_s: float | None
    note: str = ""

    def as_dict(self) -> dict:
        """Plain dict for JSON/CSV."""
        return asdict(self)


class PointFailed(HilrigError):
    """A sweep point's run did not produce a response to judge (the message says why)."""


def with_sample_time(cfg: RigConfig, period: float) -> RigConfig:
    """``cfg`` with ``controller.law.sample_time_s`` replaced (validated)."""
    return with_setting(cfg, SAMPLE_TIME_KEY, float(period), f"rig sweep: T = {period}")


def classify(growth: float | None, marginal: float) -> str:
    """``unstable`` above ``+marginal`` [1/s], ``stable`` below ``-marginal``, else ``marginal``."""
    if growth is None:
        return "marginal"
    if growth > marginal:
        return "unstable"
    if growth < -marginal:
        return "stable"
    return "marginal"


def in_process_run(cfg: RigConfig, scenario: Scenario, duration_s: float):
    """The default runner: the in-process lockstep harness."""
    return simulate(cfg, scenario, duration_s)


def measure_point(
    cfg: RigConfig,
    scenario: Scenario,
    period: float,
    duration_s: float,
    runner: Callable = in_process_run,
) -> SweepPoint:
    """Run the probe at sample time ``period`` and judge its growth.

    A run that fails (:class:`PointFailed`, another :class:`~config.errors.HilrigError`, an
    ``OSError``) gives the verdict ``failed`` with the cause in ``note``.
    """
    point_cfg = with_sample_time(cfg, period)
    rate, frequency, rho = predicted_mode(point_cfg, period)
    try:
        trajectory = runner(point_cfg, scenario, duration_s)
    except (HilrigError, OSError) as exc:
        return SweepPoint(
            T=float(period), growth_rate=None, verdict=Verdict.FAILED.value,
            predicted_growth_rate=rate, predicted_spectral_radius=rho,
            predicted_frequency_hz=frequency,
            first_saturation_s=None, note=f"{type(exc).__name__}: {exc}",
        )  # fmt: skip
    end = growth_window_end(trajectory)
    first_saturation = float(trajectory.t[end]) if end < len(trajectory.t) else None
    growth = growth_rate(trajectory.t[:end], trajectory.truth[:end][:, GROWTH_STATES])
    marginal = cfg.simulation.response.marginal_growth_per_s
    verdict = classify(growth, marginal)
    note = ""
    if trajectory.diverged:
        verdict, note = "unstable", f"diverged: {trajectory.diverged}"
    elif growth is None and first_saturation is not None:
        verdict, note = "unstable", f"saturated at t = {first_saturation:.2f} s, before a fit"
    return SweepPoint(
        T=float(period), growth_rate=growth, verdict=verdict, predicted_growth_rate=rate,
        predicted_spectral_radius=rho, predicted_frequency_hz=frequency,
        first_saturation_s=first_saturation, note=note,
    )  # fmt: skip


def growth_window_end(trajectory) -> int:
    """Index where the growth fit stops: the first control saturation (or the record's end).

    A growing response ends in saturation, and the saturated limit cycle after it says nothing
    about the loop's linear growth.  Coarse converters (8 and 10 bits) can saturate the
    elevator while the state is still small, through the observer's high gain on each LSB
    step; the fit then reads that chatter as growth, which the README's table discusses.
    """
    saturated = np.asarray(trajectory.saturated, dtype=bool).any(axis=1)
    return int(np.argmax(saturated)) if saturated.any() else len(trajectory.t)


def predicted_mode(cfg: RigConfig, period: float) -> tuple[float, float, float]:
    """Growth rate [1/s] and frequency [Hz] of the dominant non-slow closed-loop mode, and rho.

    The modes are the eigenvalues of ``rig predict``'s exact sampled closed loop at ``period``.
    """
    eigenvalues = np.linalg.eigvals(closed_loop_matrix(build_law(cfg, period)))
    rates = np.log(np.abs(eigenvalues)) / period
    fast = np.abs(np.log(eigenvalues.astype(complex))) / period >= SLOW_MODE_RATE
    pick = np.flatnonzero(fast)[np.argmax(rates[fast])] if fast.any() else int(np.argmax(rates))
    frequency = abs(np.angle(eigenvalues[pick])) / (2 * np.pi * period)
    return float(rates[pick]), float(frequency), float(np.max(np.abs(eigenvalues)))


def _measure(job) -> SweepPoint:
    return measure_point(*job)


def _unstable(point: SweepPoint) -> bool:
    return point.verdict == "unstable"


def usable_periods(cfg: RigConfig, periods: Sequence[float]) -> list[float]:
    """The grid's T above the computation delay (the law needs tau < T), each checked.

    Raises
    ------
    ConfigError
        A T is not a whole multiple of ``simulation.plant_step_s`` (naming both), or no T is
        above the delay.
    """
    for period in periods:
        try:
            check_sample_time(period, cfg.simulation.plant_step_s)
        except ValueError as exc:
            raise ConfigError(f"rig sweep: grid point T = {period} s: {exc}") from None
    delay = cfg.controller.law.computation_delay_s
    usable = [T for T in periods if T > delay]
    if not usable:
        raise ConfigError(f"rig sweep: every T of the grid is <= the computation delay {delay} s")
    return usable


def _on_plant_steps(cfg: RigConfig, values, low: float, high: float) -> list[float]:
    """``values`` moved to the nearest plant-step multiple, strictly inside ``(low, high)``."""
    h = cfg.simulation.plant_step_s
    snapped = {round(round(v / h) * h, 9) for v in values}
    return sorted(v for v in snapped if low < v < high)


def sweep(
    cfg: RigConfig,
    scenario: Scenario,
    periods: Sequence[float],
    duration_s: float,
    tolerance_s: float = 0.002,
    workers: int = 2,
    runner: Callable = in_process_run,
    progress: bool = True,
) -> dict:
    """Sweep ``periods``, refine the first stable -> unstable bracket, compare with prediction.

    Sample times not above the computation delay are left out (the law needs tau < T).

    Returns the ``rig sweep --json`` document: ``critical_T_measured``,
    ``critical_T_predicted``, ``configuration``, ``rows`` (every point, sorted by T), the
    bracket ``[T_stable, T_unstable]`` the measurement ends with, ``failed`` (the T of the
    points whose run failed) and ``interrupted``: the stop signal that ended the sweep early
    (the points that finished are kept), else ``None``.  A signal raises only while points
    run; a caller that writes the result holds signals around this call
    (:class:`~bus.runtime.signals.StopSignals`), so that one arriving after the points waits.
    """
    periods = usable_periods(cfg, periods)
    bar = tqdm(total=len(periods), desc="sweep", unit="T", disable=not progress, leave=False)
    points: list[SweepPoint] = []
    bracket, interrupted = None, None
    with process_pool(workers, ignore_interrupt=True) as pool:

        def run(batch):
            jobs = [(cfg, scenario, float(T), duration_s, runner) for T in batch]
            for point in pool.map(_measure, jobs):
                points.append(point)
                bar.update(1)

        try:
            with StopSignals(raising=True) as stops:  # a signal ends the points, not what follows
                stops.check()  # one the caller already holds
                run(periods)
                bracket = _first_bracket(sorted(points, key=lambda p: p.T))
                while bracket and bracket[1] - bracket[0] > 2 * tolerance_s:
                    low, high = bracket
                    inner = _on_plant_steps(cfg, np.linspace(low, high, workers + 2)[1:-1],
                                            low, high)
                    if not inner:
                        break
                    bar.total += len(inner)
                    run(inner)
                    ordered = sorted(points, key=lambda p: p.T)
                    candidates = [p for p in ordered if low <= p.T <= high]
                    bracket = _first_bracket(candidates) or bracket
                    if bracket == (low, high):
                        break
        except KeyboardInterrupt as exc:  # the running points finish, the queued ones not
            interrupted = getattr(exc, "signal_name", "SIGINT")
            pool.shutdown(wait=False, cancel_futures=True)
            bracket = _first_bracket(sorted(points, key=lambda p: p.T))
    bar.close()
    prediction = predict_critical_T(cfg)
    rows = sorted(points, key=lambda p: p.T)
    measured = None if not bracket else 0.5 * (bracket[0] + bracket[1])
    return {
        "critical_T_measured": measured,
        "critical_T_predicted": prediction["critical_T"],
        "bracket": list(bracket) if bracket else None,
        "tolerance_s": tolerance_s,
        "configuration": {
            **configuration(cfg),
            "scenario": scenario.name,
            "duration_s": duration_s,
        },
        "rows": [p.as_dict() for p in rows],
        "failed": [p.T for p in rows if p.verdict == Verdict.FAILED],
        "interrupted": interrupted,
    }


def _first_bracket(points: Sequence[SweepPoint]) -> tuple[float, float] | None:
    points = [p for p in points if p.verdict != Verdict.FAILED]
    for before, after in zip(points, points[1:], strict=False):
        if not _unstable(before) and _unstable(after):
            return (before.T, after.T)
    return None


def grid(t_from: float, t_to: float, step: float) -> list[float]:
    """The sweep's sample times, validated."""
    if not 0 < t_from < t_to or step <= 0:
        raise ConfigError(
            f"rig sweep: need 0 < --from < --to and --step > 0, got {t_from}, {t_to}, {step}"
        )
    return [round(float(v), 6) for v in np.arange(t_from, t_to + 0.5 * step, step)]
