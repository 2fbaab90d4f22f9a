"""
Gains for a base, tuned over the study's distribution (``fsmc tune``; doc/tuning.md).

For each law, the kinematic gains of :data:`TUNED_GAINS` are searched by scipy's
``differential_evolution`` in log space, within :func:`gain_bounds` (a decade either side of
the config's value, inside the parameter's range of :mod:`fsmc_ros.core.params` and below the
discrete stability bound of the base's rate and delay, :mod:`fsmc_ros.core.discrete`). One
evaluation of the cost simulates a batch of drawn scenarios (the study's distribution of
initial errors, disturbances, model mismatch, odometry noise, and for a velocity base its
lag, delay, slip and encoders, :func:`fsmc_ros.studies.study.draw_samples`) with the
candidate's gains, at the config's rate and limits. The training scenarios are the same
for every evaluation (common random numbers); the before / after comparison uses scenarios
drawn from a validation seed that the search never sees. Everything derives from one seed,
and the tasks are the same chunks wherever they run (:mod:`fsmc_ros.studies.cluster`), so
the same seed gives the same gains here, in local processes or on a Dask cluster.

The cost of a set of runs (doc/tuning.md)::

    J = W_FAIL F + W_ERROR E + W_CHATTER C + W_EFFORT U

- F: the share of runs that fail the study's success definition (or diverge);
- E: mean over runs of (mean|x_e| + mean|y_e|) / r_xy + mean|theta_e| / r_theta, with r_xy,
  r_theta the study's initial-error ranges [m], [rad];
- C: mean over runs of TV(v_c) / T / a_v + TV(omega_c) / T / a_omega (total variation per
  second of the commands, eq. of :mod:`fsmc_ros.core.metrics`), a_v, a_omega the
  acceleration limits (the tighter of limits.* and base.*), or v_s / 1 s, omega_s / 1 s
  when unlimited;
- U: mean over runs and samples of ((v_c / v_s)^2 + (omega_c / omega_s)^2) / 2, v_s,
  omega_s the velocity limits, or twice the reference's peaks when unlimited.

Each per-run term is clipped to [0, TERM_CAP] (a diverging run counts as failed and capped).
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
import uuid
from typing import Any
from collections.abc import Sequence

import numpy as np

from fsmc_ros.core.batch import batch_inputs, BatchSpec, prepare_batch, simulate_batch
from fsmc_ros.core.discrete import discrete_gain_bound, gain_checks, loop_delay_steps
from fsmc_ros.core.metrics import COST_INPUTS, cost_metrics_rows
from fsmc_ros.core.params import Config, ConfigError, flatten, LAWS, parameter_specs
from fsmc_ros.core.progress import ProgressBar
from fsmc_ros.core.trajectory import config_time_scale, reference_peaks, \
    trajectory_from_scenario
from fsmc_ros.studies.cluster import (chunks, CHUNK_RUNS, Executor, report_progress,
                                      task_threads)
from fsmc_ros.studies.study import draw_samples, slice_spec, StudyRanges, StudySamples

# The gains tuned per law (kinematic.*): the ones its command uses.
TUNED_GAINS: dict[str, tuple[str, ...]] = {
    'paper': ('k', 'alpha', 'beta', 'k1', 'g_hat_max'),
    'coupled': ('k', 'alpha', 'beta', 'k1', 'g_hat_max', 'k_phi'),
    'kanayama': ('k_x', 'k_y', 'k_theta'),
    'smc_sign': ('k', 'alpha', 'smc_gain_v', 'smc_gain_omega', 'k_phi'),
    'offset_ism': ('ism_k', 'ism_lambda', 'ism_offset', 'k1', 'g_hat_max'),
}
W_FAIL, W_ERROR, W_CHATTER, W_EFFORT = 1.0, 1.0, 0.1, 0.05
TERM_CAP = 10.0
SPAN = 10.0            # the search spans [value / SPAN, value x SPAN] of the config's gain
DEFAULT_BUDGET = 400   # cost evaluations per law
DEFAULT_RUNS = 200     # runs per evaluation (training scenarios)
DEFAULT_VALIDATION_RUNS = 200
TERMS = ('failure_rate', 'error', 'chattering', 'effort')
WEIGHTS = np.array([W_FAIL, W_ERROR, W_CHATTER, W_EFFORT])
# The searches (doc/tuning.md): fast (the default) and thorough (the first release's).
SEARCHES = ('fast', 'thorough')
DEFAULT_SEARCH = 'fast'
FAST_PART_RUNS = 25         # runs per chunk of the fast search's racing
FAST_STAGES = (1, 2, 4)     # chunks evaluated before each racing decision (then all)
RACE_Z = 2.0                # a set stops when this many standard errors worse
FAST_TOL_SE = 0.25          # stop when the best J improved less than this many of its
FAST_PATIENCE = 3           # standard errors (over the training runs) in this many generations
FAST_RECOMBINATION = 0.7


@dataclasses.dataclass(frozen=True)
class CostScales:
    """The normalisers of the cost terms (module docstring), resolved once per tuning."""

    position: float     # [m]
    heading: float      # [rad]
    accel_v: float      # [m/s^2]
    accel_omega: float  # [rad/s^2]
    v: float            # [m/s]
    omega: float        # [rad/s]


def study_settings(config: Config) -> tuple[float, float, StudyRanges]:
    """Duration [s], step [s] and ranges of the study for a base (its own rate)."""
    velocity = config.plant.model == 'velocity'
    duration = config.scenario.duration if velocity else 10.0
    return duration, config.scenario.dt, StudyRanges.for_config(config)


def cost_scales(config: Config, ranges: StudyRanges) -> CostScales:
    """Resolve the cost's normalisers from the base's limits and reference."""
    lim = config.limits
    v_max, w_max, a_v, a_w = lim.v_max, lim.omega_max, lim.accel_v_max, lim.accel_omega_max
    if config.plant.model == 'velocity':
        b = config.base
        v_max, w_max = min(v_max, b.v_max), min(w_max, b.omega_max)
        a_v, a_w = min(a_v, b.accel_v_max), min(a_w, b.accel_omega_max)
    traj = trajectory_from_scenario(config.scenario)
    scale = config_time_scale(config, traj).scale
    peaks = reference_peaks(traj, config.scenario.duration / scale, config.robot.half_track,
                            config.robot.wheel_radius)
    v_s = v_max if math.isfinite(v_max) else max(2.0 * peaks['v'] / scale, 0.1)
    w_s = w_max if math.isfinite(w_max) else max(2.0 * peaks['omega'] / scale, 0.1)
    return CostScales(position=ranges.position_error, heading=ranges.heading_error,
                      accel_v=a_v if math.isfinite(a_v) else v_s,
                      accel_omega=a_w if math.isfinite(a_w) else w_s, v=v_s, omega=w_s)


def peak_speed(config: Config) -> float:
    """Peak |v_r| [m/s] of the (re-timed) reference over the run."""
    traj = trajectory_from_scenario(config.scenario)
    scale = config_time_scale(config, traj).scale
    peaks = reference_peaks(traj, config.scenario.duration / scale, config.robot.half_track,
                            config.robot.wheel_radius)
    return max(peaks['v'] / scale, 1e-3)


def gain_bounds(config: Config, law: str) -> list[tuple[str, float, float]]:
    """
    (name, low, high) of every tuned gain of ``law``: the search box.

    A decade either side of the config's value (the paper's default where the config has 0),
    inside the parameter's range, and the rate gains below the discrete stability bound
    a_max = bound(d) / dt of the base's rate and loop delay d (:mod:`fsmc_ros.core.discrete`):
    k, alpha, beta, k_x, ism_k, ism_lambda <= a_max; g_hat_max <= a_max delta;
    k_theta <= a_max / v; k_y <= (a_max / v)^2; k_phi <= a_max / v^2, v the reference's peak
    speed.
    """
    specs = parameter_specs()
    defaults = Config().kinematic
    a_max = discrete_gain_bound(loop_delay_steps(config)) / config.scenario.dt
    v = peak_speed(config)
    p = config.kinematic
    caps = {'k': a_max, 'alpha': a_max, 'beta': a_max, 'k_x': a_max, 'ism_k': a_max,
            'ism_lambda': a_max,
            'g_hat_max': a_max * p.delta, 'k_theta': a_max / v, 'k_y': (a_max / v) ** 2,
            'k_phi': a_max / (v * v)}
    out = []
    for name in TUNED_GAINS[law]:
        meta = specs[f'kinematic.{name}']
        value = float(getattr(p, name)) or float(getattr(defaults, name))
        lo = max(value / SPAN, meta['lo'] if meta['lo'] > 0.0 else 0.0, 1e-6)
        hi = min(value * SPAN, meta['hi'], caps.get(name, math.inf))
        if hi <= lo:  # the config's value is past its cap: search a decade below the cap
            lo = hi / SPAN
        out.append((name, lo, hi))
    return out


def run_terms(config: Config, spec: BatchSpec, recovery: float, scales: CostScales,
              inputs: Any = None) -> np.ndarray:
    """
    Per-run cost terms (N, 4): failure, error, chattering, effort (module docstring).

    Only the series and metrics of the cost (:data:`fsmc_ros.core.metrics.COST_INPUTS`,
    :func:`fsmc_ros.core.metrics.cost_metrics_rows`: the values of the full metrics bit for
    bit). ``inputs``: the batch's kept inputs (:func:`fsmc_ros.core.batch.batch_inputs` of
    ``config`` but its gains, ``spec`` and :data:`COST_INPUTS`).
    """
    result = simulate_batch(config, spec, record=COST_INPUTS,
                            progress=lambda k, n: report_progress(k / max(n, 1)),
                            threads=task_threads(), inputs=inputs)
    windows = result.windows()
    rows = {k: (v if v.ndim == 1 else v.T) for k, v in result.data.items()}  # (runs, n)
    m = cost_metrics_rows(rows, [w[0] for w in windows], config.scenario.threshold)
    v_c, w_c = result.data['v_c'], result.data['omega_c']
    with np.errstate(all='ignore'):
        effort = 0.5 * np.mean((v_c / scales.v) ** 2 + (w_c / scales.omega) ** 2, axis=0)
        error = (m['mean_abs_xe'] / scales.position + m['mean_abs_ye'] / scales.position
                 + m['mean_abs_theta_e'] / scales.heading)
        chatter = (m['tv_rate_v_c'] / scales.accel_v
                   + m['tv_rate_omega_c'] / scales.accel_omega)
    # run_success of the study: converged before the disturbance, settled again within
    # ``recovery`` of its end (and stayed); no disturbance: converged is enough
    start = np.array([w[0] for w in windows])
    end = np.array([w[1] for w in windows])
    before, after = m['convergence_time_before_s'], m['convergence_time_after_s']
    with np.errstate(invalid='ignore'):
        recovered = ~np.isfinite(start) | (~np.isnan(after) & (after <= end + recovery))
    success = ~np.isnan(before) & recovered
    bad = m['diverged'] | ~success
    terms = np.column_stack([bad.astype(float), error, chatter, effort])
    terms[~np.isfinite(terms)] = TERM_CAP
    return np.clip(terms, 0.0, TERM_CAP)


# Per process: the kept inputs of the batches of the tasks it ran (key -> inputs, bytes).
_KEPT: dict[Any, tuple[Any, int]] = {}
KEEP_BYTES = 256 * 2 ** 20  # at most this much kept per process


def _kept_inputs(key: Any, config: Config, spec: BatchSpec) -> Any:
    """Return the batch inputs of ``key`` (a chunk of an Evaluator), made once and kept."""
    if key in _KEPT:
        return _KEPT[key][0]
    inputs = batch_inputs(config, spec, COST_INPUTS)
    size = 0 if inputs.noise is None else int(inputs.noise.nbytes)
    while _KEPT and sum(b for _, b in _KEPT.values()) + size > KEEP_BYTES:
        del _KEPT[next(iter(_KEPT))]  # the oldest first
    _KEPT[key] = (inputs, size)
    return inputs


def _terms_task(task: tuple[Config, BatchSpec, float, CostScales, Any]) -> np.ndarray:
    """
    One task of an :class:`Executor`: the cost terms of one chunk of runs.

    The task's key names its chunk (the same scenarios and config but the gains for every
    task of the key), so a process sets up a chunk's batch once (None: no keeping).
    """
    config, spec, recovery, scales, key = task
    inputs = None if key is None else _kept_inputs(key, config, spec)
    return run_terms(config, spec, recovery, scales, inputs)


def combine(terms: np.ndarray) -> dict[str, float]:
    """Return the cost J and the mean terms of a set of runs (terms as :func:`run_terms`)."""
    mean = terms.mean(axis=0)
    cost = W_FAIL * mean[0] + W_ERROR * mean[1] + W_CHATTER * mean[2] + W_EFFORT * mean[3]
    return {'cost': float(cost), **{k: float(v) for k, v in zip(TERMS, mean)}}


WORST = np.array([[1.0, TERM_CAP, TERM_CAP, TERM_CAP]])  # the terms of an unstable set


class Evaluator:
    """
    The cost of gain sets over fixed scenarios, each set split in chunks of runs.

    A chunk is one task (:data:`fsmc_ros.studies.cluster.CHUNK_RUNS` runs, or ``part_runs``);
    the chunks of the gain sets of one call run together. Every process keeps a chunk's
    batch inputs for the next gain set (:func:`_terms_task`): they do not depend on it.
    """

    def __init__(self, base: Config, law: str, samples: StudySamples, recovery: float,
                 scales: CostScales, executor: Executor, screen: bool = True,
                 part_runs: int = CHUNK_RUNS) -> None:
        self.screen = screen  # skip (worst cost) gain sets past the stability bound
        self.base = base.with_values(kinematic__law=law)
        self.names = TUNED_GAINS[law]
        self.slices = chunks(samples.spec.size, part_runs)
        self.parts = [slice_spec(samples.spec, part) for part in self.slices]
        self.size = samples.spec.size
        self.recovery = recovery
        self.scales = scales
        self.executor = executor
        self.token = uuid.uuid4().hex  # names this evaluator's chunks in the processes
        self.count = 0.0  # gain sets evaluated (a set on a share of the chunks: that share)
        self.on_done: Any = None  # called with the count after every set

    def config(self, gains: Sequence[float]) -> Config:
        """Return the base config with ``gains`` (in :data:`TUNED_GAINS` order)."""
        return self.base.with_values(**{f'kinematic__{n}': float(g)
                                        for n, g in zip(self.names, gains)})

    def unstable(self, config: Config) -> bool:
        """Whether a tuned gain's loop rate is past the discrete stability bound."""
        return any(not c.stable for c in gain_checks(config, peak_speed(config))
                   if 'kinematic.' in c.name)

    def terms(self, gain_sets: Sequence[Sequence[float]],
              parts: Sequence[Sequence[int]] | None = None) -> list[np.ndarray | None]:
        """
        Return each gain set's per-run terms, an array (runs, 4), on its chunks ``parts[i]``.

        By default every chunk; the runs in chunk order; None for a set past its stability
        bound (not simulated).
        All the sets' chunks are one map of tasks.
        """
        every = list(range(len(self.parts)))
        parts = [every] * len(gain_sets) if parts is None else [list(p) for p in parts]
        configs = [self.config(g) for g in gain_sets]
        run = [not (self.screen and self.unstable(c)) for c in configs]
        tasks = [(configs[i], self.parts[p], self.recovery, self.scales, (self.token, p))
                 for i in range(len(configs)) if run[i] for p in parts[i]]
        share = sum(sum(self.slices[p].stop - self.slices[p].start for p in parts[i])
                    for i in range(len(configs))) / self.size
        done0 = self.count

        def progress(done: float, total: int) -> None:
            if self.on_done is not None:
                self.on_done(done0 + share * done / max(total, 1))

        results = self.executor.map(_terms_task, tasks, progress)
        out: list[np.ndarray | None] = []
        k = 0
        for i in range(len(configs)):
            if run[i]:
                out.append(np.concatenate(results[k:k + len(parts[i])]))
                k += len(parts[i])
            else:
                out.append(None)
        self.count = done0 + share
        if self.on_done is not None:
            self.on_done(self.count)
        return out

    def evaluate(self, gain_sets: Sequence[Sequence[float]]) -> list[dict[str, float]]:
        """Cost and terms of every gain set (one batch of runs each, all sets at once)."""
        return [combine(t) if t is not None else dict(combine(WORST), unstable=1.0)
                for t in self.terms(gain_sets)]


@dataclasses.dataclass
class LawTuning:
    """The outcome of tuning one law."""

    law: str
    gains_before: dict[str, float]
    gains: dict[str, float]
    bounds: dict[str, tuple[float, float]]
    training_before: dict[str, float]
    training_after: dict[str, float]
    validation_before: dict[str, float]
    validation_after: dict[str, float]
    evaluations: float  # gain sets evaluated (one on a share of the runs: that share)
    generations: int
    search: str
    # the last population's complete sets, best first: gains, training cost J and its
    # standard error over the runs (the thorough search: the best set only); the first is
    # ``gains``. fsmc calibrate picks among those near the best by its run's prediction.
    finalists: list[dict[str, Any]] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class TuneResult:
    """Every tuned law, the chosen one and the config to write."""

    laws: dict[str, LawTuning]
    best: str
    config: Config
    validation_before: dict[str, float]  # the config as given (its law and gains)
    settings: dict[str, Any]
    wall_s: float

    def summary(self) -> dict[str, Any]:
        """
        JSON-ready: before (the config as given) and after (the chosen law) at the top.

        Every tuned law, with its own before / after, is under ``laws``.
        """
        b, before = self.laws[self.best], self.validation_before
        return {
            'law': self.best, 'law_before': self.settings['law_before'], 'gains': b.gains,
            'gains_before': b.gains_before,
            'validation_cost_before': before['cost'],
            'validation_cost_after': b.validation_after['cost'],
            'success_rate_before': 1.0 - before['failure_rate'],
            'success_rate_after': 1.0 - b.validation_after['failure_rate'],
            'validation_before': before, 'validation_after': b.validation_after,
            'laws': {law: dataclasses.asdict(t) for law, t in self.laws.items()},
            'settings': self.settings, 'wall_s': self.wall_s,
            'cost': {'formula': f'J = {W_FAIL:g} F + {W_ERROR:g} E + {W_CHATTER:g} C '
                                f'+ {W_EFFORT:g} U',
                     'doc': 'doc/tuning.md'}}


def tuning_seeds(seed: int) -> tuple[int, int, int]:
    """Return the training, validation and optimizer seeds, all derived from ``seed``."""
    train, val, opt = np.random.SeedSequence(seed).generate_state(3)
    return int(train), int(val), int(opt)


def population_size(budget: int, dims: int) -> int:
    """Return the population of the thorough search's differential evolution for a budget."""
    return max(5, min(3 * dims, budget // 8))


def fast_population_size(dims: int) -> int:
    """Return the population of the fast search's differential evolution."""
    return max(5, 2 * dims)


def tune(config: Config, laws: Sequence[str] | None = None,
         budget: int = DEFAULT_BUDGET, seed: int = 0, runs: int = DEFAULT_RUNS,
         validation_runs: int = DEFAULT_VALIDATION_RUNS, scheduler: str | None = None,
         jobs: int | None = None, progress: bool = True,
         duration: float | None = None, search: str = DEFAULT_SEARCH) -> TuneResult:
    """
    Tune the gains of every law of ``laws`` (default: the config's) for the base ``config``.

    At most ``budget`` cost evaluations per law, each a batch of ``runs`` training
    scenarios; before and after are compared on ``validation_runs`` scenarios of the
    validation seed. The law with the lowest validation cost after tuning is chosen.
    ``duration`` [s] overrides the study's run length (:func:`study_settings`). ``search``:
    ``fast`` (racing, a stop on convergence) or ``thorough`` (the whole budget, every set on
    every run: the first release's search); doc/tuning.md.
    """
    if search not in SEARCHES:
        raise ValueError(f'--search {search!r}: expected one of {", ".join(SEARCHES)}')
    laws = list(laws) if laws else [config.kinematic.law]
    for law in laws:
        if law not in LAWS:
            raise ValueError(f'unknown law {law!r}; known: {", ".join(LAWS)}')
    if budget < 5:
        raise ValueError(f'--budget = {budget}: need at least 5 evaluations')
    if runs < 1 or validation_runs < 1:
        raise ValueError('--runs and --validation-runs must be at least 1')
    study_duration, dt, ranges = study_settings(config)
    duration = study_duration if duration is None else float(duration)
    base = config.with_values(scenario__duration=duration, scenario__dt=dt)
    train_seed, val_seed, opt_seed = tuning_seeds(seed)
    train = draw_samples(runs, train_seed, base, ranges)
    valid = draw_samples(validation_runs, val_seed, base, ranges)
    scales = cost_scales(base, ranges)
    t0 = time.perf_counter()
    jobs = (os.cpu_count() or 1) if jobs is None else max(1, jobs)
    out: dict[str, LawTuning] = {}
    with Executor(scheduler, jobs) as executor:
        executor.connect()
        where = executor.where(jobs)
        if where != 'dask':
            # compile (or load) the batch kernel once, here, before the workers fork
            prepare_batch(base, train.spec, threads=None if where == 'here' else 1)
        for law in laws:
            out[law] = _tune_law(base, law, train, valid, ranges, scales, executor, budget,
                                 opt_seed, progress, search)
        # "before" is the config as given (its own law and gains), also when that law was
        # not among the tuned ones or another law is chosen.
        own = base.kinematic.law
        if own in out:
            before = out[own].validation_before
        else:
            ev = Evaluator(base, own, valid, ranges.recovery, scales, executor, screen=False)
            before = _with_noise(ev.terms([[getattr(base.kinematic, n)
                                            for n in TUNED_GAINS[own]]])[0])
    best = min(laws, key=lambda law: (out[law].validation_after['cost'], laws.index(law)))
    tuned = config.with_values(kinematic__law=best,
                               **{f'kinematic__{n}': g for n, g in out[best].gains.items()})
    settings = {'seed': seed, 'training_seed': train_seed, 'validation_seed': val_seed,
                'budget': budget, 'search': search, 'runs': runs,
                'validation_runs': validation_runs,
                'duration_s': duration, 'dt_s': dt, 'plant_model': base.plant.model,
                'trajectory': base.scenario.trajectory, 'reference': base.scenario.reference,
                'laws': laws, 'law_before': base.kinematic.law, 'ranges': ranges.describe(),
                'scales': dataclasses.asdict(scales),
                'weights': {'failure': W_FAIL, 'error': W_ERROR, 'chattering': W_CHATTER,
                            'effort': W_EFFORT}}
    return TuneResult(out, best, tuned, before, settings, time.perf_counter() - t0)


def _tune_law(base: Config, law: str, train: StudySamples, valid: StudySamples,
              ranges: StudyRanges, scales: CostScales, executor: Executor, budget: int,
              opt_seed: int, progress: bool, search: str) -> LawTuning:
    bounds = gain_bounds(base, law)
    names = [b[0] for b in bounds]
    lo = np.log10([b[1] for b in bounds])
    hi = np.log10([b[2] for b in bounds])
    fast = search == 'fast'
    trainer = Evaluator(base, law, train, ranges.recovery, scales, executor,
                        part_runs=FAST_PART_RUNS if fast else CHUNK_RUNS)
    validator = Evaluator(base, law, valid, ranges.recovery, scales, executor, screen=False)
    before = {n: float(getattr(base.kinematic, n)) for n in names}
    # The config's own gains (clipped into the box) are a member of the first population:
    # the search can only improve on them (on the training scenarios).
    own = np.clip(np.log10([max(v, 1e-12) for v in before.values()]), lo, hi)
    rng = np.random.default_rng([opt_seed, LAWS.index(law)])
    bar = ProgressBar(budget, f'tune {law}: at most {budget} evaluations x '
                              f'{train.spec.size} runs ({search} search)') \
        if progress else None
    best = [math.inf]

    def on_done(count: float) -> None:
        if bar is not None:
            bar.update(min(count, budget),
                       f'best J {best[0]:.4f}' if math.isfinite(best[0]) else '')

    trainer.on_done = on_done
    run = _fast_search if fast else _thorough_search
    found, baseline, generations = run(trainer, lo, hi, own, rng, budget, opt_seed, best)
    if bar is not None:
        bar.update(budget, f'best J {best[0]:.4f}')
        bar.close()
    gains = {n: float(g) for n, g in zip(names, found['gains'])}
    val = validator.terms([list(before.values()), list(gains.values())])
    val_before, val_after = (_with_noise(t) for t in val)
    finalists = [{'gains': {n: float(g) for n, g in zip(names, f['gains'])},
                  'cost': float(f['cost']), 'cost_se': float(f['cost_se'])}
                 for f in found.get('finalists', [])] or [
        {'gains': gains, 'cost': float(found['result']['cost']), 'cost_se': math.nan}]
    return LawTuning(law, before, gains, {n: (b[1], b[2]) for n, b in zip(names, bounds)},
                     baseline, found['result'], val_before, val_after,
                     round(trainer.count, 3), generations, search, finalists)


def _with_noise(terms: np.ndarray | None) -> dict[str, float]:
    """:func:`combine`, with the standard error of the cost over the runs (``cost_se``)."""
    if terms is None:
        return dict(combine(WORST), unstable=1.0, cost_se=0.0)
    per_run = terms @ WEIGHTS
    se = float(np.std(per_run, ddof=1) / math.sqrt(len(per_run))) if len(per_run) > 1 \
        else math.inf
    return dict(combine(terms), cost_se=se)


def _thorough_search(trainer: Evaluator, lo: np.ndarray, hi: np.ndarray, own: np.ndarray,
                     rng: np.random.Generator, budget: int, opt_seed: int,
                     best: list[float]) -> tuple[dict[str, Any], dict[str, float], int]:
    """
    Search as the first release: scipy's differential evolution, every set on every run.

    Return the best set evaluated (its gains and training terms), the first population's
    first member's terms (the config's gains) and the generations run.
    """
    from scipy.optimize import differential_evolution
    from scipy.stats import qmc
    size = population_size(budget, len(lo))
    init = qmc.LatinHypercube(d=len(lo), rng=rng).random(size) * (hi - lo) + lo
    init[0] = own
    first: dict[str, Any] = {}
    # The best gain set evaluated (DE's selection is greedy: it is its result) and its terms.
    found: dict[str, Any] = {}
    generations = [0]

    def cost(x: np.ndarray) -> np.ndarray:
        # vectorized: x is (dims, population), in log10 of the gains
        sets = [10.0 ** x[:, j] for j in range(x.shape[1])]
        results = trainer.evaluate(sets)
        generations[0] += 1
        if not first:
            first['baseline'] = results[0]
        values = np.array([r['cost'] for r in results])
        j = int(np.argmin(values))
        if values[j] < best[0]:
            best[0] = float(values[j])
            found.update(gains=sets[j], result=results[j])
        return values

    maxiter = max(budget // size - 1, 0)
    try:
        differential_evolution(cost, list(zip(lo, hi)), init=init, maxiter=maxiter,
                               polish=False, vectorized=True, updating='deferred', tol=0.0,
                               atol=0.0, rng=np.random.default_rng([opt_seed, 99]))
    except RuntimeError as exc:  # scipy wraps what the cost raised: give the cause back
        if isinstance(exc.__cause__, ConfigError):
            raise exc.__cause__ from None
        raise
    return found, first.get('baseline', {}), generations[0]


class _Member:
    """A gain set of the fast search: its point in the unit box and its terms so far."""

    def __init__(self, unit: np.ndarray, gains: np.ndarray) -> None:
        self.unit = unit
        self.gains = gains
        self.terms = np.empty((0, 4))  # per run, of the first chunks (all: complete)
        self.chunks = 0                # the chunks evaluated
        self.unstable = False

    def costs(self) -> np.ndarray:
        """Per-run cost of the runs evaluated so far."""
        return self.terms @ WEIGHTS

    def estimate(self) -> float:
        """Return the cost J of the runs evaluated so far (all of them once complete)."""
        return combine(self.terms)['cost']


def _fast_search(trainer: Evaluator, lo: np.ndarray, hi: np.ndarray, own: np.ndarray,
                 rng: np.random.Generator, budget: int, opt_seed: int,
                 best: list[float]) -> tuple[dict[str, Any], dict[str, float], int]:
    """
    Differential evolution with racing and a stop on convergence (doc/tuning.md).

    ``best1bin`` as the thorough search (mutation dithered in [0.5, 1), recombination 0.7,
    deferred updating), on a smaller population (:func:`fast_population_size`). A gain
    set is evaluated chunk by chunk of the training runs (stages of
    :data:`FAST_STAGES` chunks of :data:`FAST_PART_RUNS` runs, the sets of a generation
    together): after each stage, one that is worse than its reference on the runs so far
    by more than :data:`RACE_Z` standard errors of the paired per-run differences stops
    there (common random numbers: the same runs for every set). The reference is the
    trial's target in the population, or the best complete set where the target itself
    stopped early; a trial that stopped early is rejected unless its target did too and it
    does better on their common runs. The search stops when every member is complete (none
    stopped early against the best) and the best cost has improved by less than
    :data:`FAST_TOL_SE` of its standard errors over the training runs in
    :data:`FAST_PATIENCE` generations, or when ``budget`` evaluations
    leave no room for another generation (a set on a share of the runs counts as that
    share). Return as :func:`_thorough_search`, with the last population's complete stable
    sets, best first, under ``finalists`` (gains, their :func:`_with_noise` terms).
    """
    dims = len(lo)
    n_chunks = len(trainer.parts)
    stages = sorted({min(s, n_chunks) for s in FAST_STAGES} | {n_chunks})
    size = fast_population_size(dims)
    opt = np.random.default_rng([opt_seed, 98])
    unit0 = _latin_hypercube(rng, size, dims)
    unit0[0] = (own - lo) / np.where(hi > lo, hi - lo, 1.0)

    def member(unit: np.ndarray) -> _Member:
        return _Member(unit, 10.0 ** (lo + unit * (hi - lo)))

    def extend(needs: list[tuple[_Member, int]]) -> None:
        """Evaluate each member's chunks up to its count, all in one map."""
        needs = [(m, k) for m, k in needs if not m.unstable and k > m.chunks]
        if not needs:
            return
        got = trainer.terms([m.gains for m, _ in needs],
                            [range(m.chunks, k) for m, k in needs])
        for (m, k), t in zip(needs, got):
            if t is None:  # past its stability bound: the worst terms on every run
                m.unstable = True
                m.terms = np.repeat(WORST, trainer.size, axis=0)
                m.chunks = n_chunks
            else:
                m.terms = np.concatenate([m.terms, t])
                m.chunks = k

    def worse(m: _Member, ref: _Member) -> bool:
        """Whether m is worse than ref on their common runs beyond the racing margin."""
        n = min(len(m.terms), len(ref.terms))
        if n < 2:
            return False
        d = m.costs()[:n] - ref.costs()[:n]
        return float(np.mean(d)) > RACE_Z * float(np.std(d, ddof=1)) / math.sqrt(n)

    def race(cands: list[_Member], refs: list[_Member | None]) -> None:
        """Evaluate the candidates stage by stage, each stopping when worse than its ref."""
        live = list(range(len(cands)))
        for stage in stages:
            needs = [(cands[i], stage) for i in live]
            needs += [(r, n_chunks) for r in {id(r): r for r in refs if r is not None
                                              and r.chunks < n_chunks}.values()]
            extend(needs)
            live = [i for i in live if not cands[i].unstable and cands[i].chunks < n_chunks
                    and not (refs[i] is not None and worse(cands[i], refs[i]))]
            if not live:
                return

    pop = [member(u) for u in unit0]
    pop[0].gains = 10.0 ** own  # the config's gains as the thorough search has them
    # The first population: every member on the first stage, the best of it to the end, the
    # others raced against that one.
    extend([(m, stages[0]) for m in pop])
    lead = min(pop, key=lambda m: (m.estimate(), pop.index(m)))
    race(pop, [None if m is lead or m is pop[0] else lead for m in pop])
    baseline = pop[0]
    complete = [m for m in pop if m.chunks == n_chunks]
    top = min(complete, key=lambda m: m.estimate())
    history = [top.estimate()]
    best[0] = history[-1]
    generations = 1
    while trainer.count + size <= budget + 1e-9:  # room for a generation of complete sets
        f = opt.uniform(0.5, 1.0)
        trials = []
        for j in range(size):
            r1, r2 = opt.choice([i for i in range(size) if i != j], 2, replace=False)
            mutant = top.unit + f * (pop[r1].unit - pop[r2].unit)
            cross = opt.random(dims) < FAST_RECOMBINATION
            cross[opt.integers(dims)] = True
            trial = np.where(cross, mutant, pop[j].unit)
            out = (trial < 0.0) | (trial > 1.0)
            trial[out] = opt.random(int(out.sum()))  # as scipy: a fresh draw in the box
            trials.append(member(trial))
        refs = [pop[j] if pop[j].chunks == n_chunks else top for j in range(size)]
        race(trials, refs)
        for j, t in enumerate(trials):
            # DE's selection, on the runs both have (all of them for two complete sets); a
            # trial that stopped early against a complete target is rejected
            target = pop[j]
            if t.chunks == n_chunks or target.chunks < n_chunks:
                n = min(len(t.terms), len(target.terms))
                if combine(t.terms[:n])['cost'] <= combine(target.terms[:n])['cost']:
                    pop[j] = t
        generations += 1
        complete = [m for m in pop if m.chunks == n_chunks]
        top = min(complete, key=lambda m: m.estimate())
        history.append(top.estimate())
        best[0] = history[-1]
        if trainer.on_done is not None:
            trainer.on_done(trainer.count)
        # Converged: every member is complete (none is clearly worse than the best) and the
        # best has stopped improving.
        tol = FAST_TOL_SE * _with_noise(top.terms)['cost_se']
        if len(complete) == size and len(history) > FAST_PATIENCE and \
                history[-1 - FAST_PATIENCE] - history[-1] < tol:
            break
    finalists = []
    for m in sorted(complete, key=lambda m: m.estimate()):
        if m.unstable or any(np.array_equal(m.gains, f['gains']) for f in finalists):
            continue
        finalists.append({'gains': m.gains, **_with_noise(m.terms)})
    return {'gains': top.gains, 'result': combine(top.terms), 'finalists': finalists}, \
        combine(baseline.terms), generations


def _latin_hypercube(rng: np.random.Generator, size: int, dims: int) -> np.ndarray:
    """Draw a Latin hypercube sample (size, dims) in the unit box (scipy's qmc)."""
    from scipy.stats import qmc
    return qmc.LatinHypercube(d=dims, rng=rng).random(size)


def render_params(result: TuneResult, source: str | None = None, config: Config | None = None,
                  note: str = '') -> str:
    """
    Render the tuned parameter file: ``/**: ros__parameters:`` with the whole tuned config.

    ``config`` replaces the tune's (another choice among its gains, fsmc calibrate's), and
    ``note`` says which, at the end of the header.

    The node sections of the ``source`` file (``kinematic_controller: ros__parameters:``
    ...) follow unchanged, so the file replaces the source for ``fsmc sim --config``,
    ``fsmc bringup --config`` and ``ros2 run ... --params-file``.
    """
    import yaml
    from fsmc_ros.core.config import find_config, render_yaml
    b, before = result.laws[result.best], result.validation_before
    s = result.settings
    written = result.config if config is None else config
    law = written.kinematic.law
    # the gains in the file (the tune's best, or the set chosen among its finalists)
    gains = ', '.join(f'{n} = {getattr(written.kinematic, n):.6g}' for n in TUNED_GAINS[law])
    header = '\n'.join([
        f'Gains tuned by fsmc tune from {source or "the default config"} (seed {s["seed"]}, '
        f'budget {s["budget"]} x {s["runs"]} runs).',
        f'law {law} (was {s["law_before"]}): {gains}',
        ('' if config is None else "the tune's best, ")
        + f'validation ({s["validation_runs"]} runs, seed {s["validation_seed"]}): cost '
        f'{before["cost"]:.4f} -> {b.validation_after["cost"]:.4f}, success '
        f'{100 * (1 - before["failure_rate"]):.1f} % -> '
        f'{100 * (1 - b.validation_after["failure_rate"]):.1f} %',
        'Cost and search: doc/tuning.md.'] + ([note] if note else []))
    text = render_yaml(written, header)
    if source is not None:
        data = yaml.safe_load(find_config(source).read_text(encoding='utf-8'))
        # The config's own sections are all in /** (load_config merged them into the
        # tuned config): a copy under a node section would override the tuned gains.
        sections = {key.split('.', 1)[0] for key in flatten(Config())}
        nodes = {}
        for node, body in (data or {}).items():
            if node == '/**' or not (isinstance(body, dict)
                                     and isinstance(body.get('ros__parameters'), dict)):
                continue
            own = {k: v for k, v in body['ros__parameters'].items()
                   if k.split('.', 1)[0] not in sections}
            if own:
                nodes[node] = {'ros__parameters': own}
        if nodes:
            text += '\n' + yaml.safe_dump(nodes, sort_keys=False, default_flow_style=False)
    return text
