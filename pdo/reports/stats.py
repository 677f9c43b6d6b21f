"""rliable's statistics for ``pdo report``, pure: score matrices in, estimates out (no files, no plots).

Agarwal et al., *Deep RL at the Edge of the Statistical Precipice* (2021), through the ``rliable``
package: the field's standard for a handful of seeds.

- **Score matrix**: ``(num_seeds x num_tasks)``, one row per finished run. The report passes one task
  at a time (one column): its metrics have no common scale across tasks to normalise by.
- **IQM**: the interquartile mean, the mean of the middle 50% of all scores (``scipy.stats.trim_mean``
  cutting 25% at each end, rounded down: with fewer than four scores it cuts none, the plain mean).
- **95% CI**: the percentile stratified bootstrap over seeds (each task's runs resampled with
  replacement), ``REPS`` resamples.
- **Probability of improvement** ``P(X > Y)``: the chance that a run of X scores above a run of Y,
  over every pair of their runs (the Mann-Whitney U statistic over ``n_x * n_y``, ties counting one
  half), averaged over tasks; its CI resamples X's and Y's runs independently. Unlike the claims'
  seed-by-seed check, runs are not paired by seed number.
- **Performance profile**: at each threshold tau, the fraction of runs scoring above tau, with a
  95% bootstrap band.

Determinism: rliable draws its bootstrap indices from numpy's *global* generator
(``np.random.choice`` in its ``StratifiedBootstrap.update_indices``; the ``random_state`` it hands to
arch is not used for them, and arch deprecates it), so each estimate seeds that generator with
``SEED`` and gives the caller's state back afterwards: an estimate does not depend on what was
computed before it, and the report is the same on every run.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from .tables import fmt, number

SEED = 0
# bootstrap resamples (rliable's default 50000 takes minutes per report): for 6 runs, the CI's ends moved
# by up to 7% of its width across bootstrap seeds (10% at 200), a few seeds' resamples having few values
REPS = 2000
CONFIDENCE = 0.95
PROFILE_POINTS = 101
NAN = float("nan")


@dataclass(frozen=True)
class Estimate:
    value: float
    low: float  # the CI's ends
    high: float
    n: int  # runs behind it (for an improvement: X's runs; ``m`` Y's)
    m: int = 0


@dataclass(frozen=True)
class Profile:
    taus: np.ndarray
    curves: dict[str, np.ndarray]  # name -> fraction of runs above each tau
    low: dict[str, np.ndarray]  # the 95% band's ends
    high: dict[str, np.ndarray]


@contextmanager
def seeded(seed: int) -> Iterator[None]:
    """numpy's global generator seeded for a block, its previous state put back after."""
    state = np.random.get_state()  # noqa: NPY002 - rliable draws from the legacy global generator
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


def column(values: Iterable[float | None]) -> np.ndarray:
    """One task's scores as a ``(num_seeds x 1)`` matrix, missing and non-finite values left out."""
    xs = [v for v in (number(v) for v in values) if math.isfinite(v)]
    return np.asarray(xs, float).reshape(-1, 1)


def _matrix(scores) -> np.ndarray:
    scores = np.asarray(scores, float)
    return scores.reshape(-1, 1) if scores.ndim == 1 else scores


def _iqm(scores: np.ndarray) -> np.ndarray:
    from rliable import metrics

    return np.array([metrics.aggregate_iqm(scores)])


def iqm(scores, reps: int = REPS, seed: int = SEED) -> Estimate:
    """The IQM of a score matrix (or a 1-D array of one task's runs) and its 95% bootstrap CI."""
    from rliable import library as rly

    scores = _matrix(scores)
    n = scores.shape[0]
    if n == 0:
        return Estimate(NAN, NAN, NAN, 0)
    if np.ptp(scores) == 0:  # every resample is the same matrix: no bootstrap needed
        value = float(_iqm(scores)[0])
        return Estimate(value, value, value, n)
    with seeded(seed):
        point, interval = rly.get_interval_estimates({"x": scores}, _iqm, reps=reps,
                                                     confidence_interval_size=CONFIDENCE)
    return Estimate(float(point["x"][0]), float(interval["x"][0, 0]), float(interval["x"][1, 0]), n)


def improvement(x, y, reps: int = REPS, seed: int = SEED) -> Estimate:
    """``P(X > Y)`` of two score matrices with the same tasks (columns), and its 95% bootstrap CI."""
    from rliable import library as rly
    from rliable import metrics

    x, y = _matrix(x), _matrix(y)
    n, m = x.shape[0], y.shape[0]
    if n == 0 or m == 0:
        return Estimate(NAN, NAN, NAN, n, m)
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"score matrices of {x.shape[1]} and {y.shape[1]} tasks")
    if np.ptp(x) == 0 and np.ptp(y) == 0:  # constant runs on both sides: every resample agrees
        value = float(metrics.probability_of_improvement(x, y))
        return Estimate(value, value, value, n, m)
    with seeded(seed):
        point, interval = rly.get_interval_estimates({"p": [x, y]}, metrics.probability_of_improvement, reps=reps,
                                                     confidence_interval_size=CONFIDENCE)
    low, high = np.asarray(interval["p"], float).ravel()  # (2 x 1): the CI's ends
    return Estimate(float(point["p"]), float(low), float(high), n, m)


def profile_taus(scores: Iterable, points: int = PROFILE_POINTS) -> np.ndarray:
    """Thresholds spanning every score, padded by 5% of the span (1 for one value) so that each
    curve starts at 1 and ends at 0."""
    values = np.concatenate([_matrix(s).ravel() for s in scores] or [np.asarray([])])
    if not len(values):
        return np.asarray([])
    low, high = float(values.min()), float(values.max())
    pad = 0.05 * (high - low) if high > low else 1.0
    return np.linspace(low - pad, high + pad, points)


def _above(scores: np.ndarray, taus) -> np.ndarray:
    """rliable's score distribution (its ``run_score_deviation`` at each tau), vectorised: its own
    loops over taus in Python, 101 taus x ``REPS`` resamples per method."""
    return (np.asarray(scores, float).reshape(-1, 1) > np.asarray(taus, float)).mean(axis=0)


def performance_profile(scores: Mapping[str, np.ndarray], taus: Sequence[float] | None = None,
                        reps: int = REPS, seed: int = SEED) -> Profile:
    """The score distribution of each method (name -> its score matrix; methods without scores left
    out) at ``taus`` (default: ``profile_taus`` of all of them), with 95% bootstrap bands."""
    from rliable import library as rly

    scores = {k: _matrix(v) for k, v in scores.items() if _matrix(v).size}
    taus = profile_taus(scores.values()) if taus is None else np.asarray(taus, float)
    curves, low, high = {}, {}, {}
    for name, matrix in scores.items():  # one at a time: each band from the same seed, whatever came first
        with seeded(seed):
            point, interval = rly.create_performance_profile({name: matrix}, taus, custom_profile_func=_above,
                                                             reps=reps, confidence_interval_size=CONFIDENCE)
        curves[name], low[name], high[name] = point[name], interval[name][0], interval[name][1]
    return Profile(taus, curves, low, high)


def fmt_estimate(estimate: Estimate, places: int = 1) -> str:
    """``value [low, high]``; the value alone for one run (a bootstrap of one run is that run); ``–``
    without runs."""
    if not math.isfinite(estimate.value):
        return "–"
    if estimate.n <= 1 and estimate.m <= 1:
        return fmt(estimate.value, places)
    return f"{fmt(estimate.value, places)} [{fmt(estimate.low, places)}, {fmt(estimate.high, places)}]"


def improvement_sentence(subject: str, other: str, estimate: Estimate) -> str:
    """The probability of improvement in words, for a claim's list."""
    if estimate.n == 0 or estimate.m == 0:
        return f"P({subject} > {other}): not estimated (no finished run of {subject if not estimate.n else other})"
    return (f"P({subject} > {other}) = {fmt_estimate(estimate, 2)} (rliable's probability of improvement, 95% CI, "
            f"over all {estimate.n} x {estimate.m} pairs of runs)")
