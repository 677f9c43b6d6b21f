"""``pdo report``'s rliable statistics (pdo/reports/stats.py) against hand-worked numbers and
closed forms: the IQM, its bootstrap CI, the probability of improvement, the performance profile,
and the seeding that makes the report the same on every run."""
# ruff: noqa: NPY002 - rliable draws from numpy's legacy global generator: these tests set and read it

import numpy as np
import pytest
import scipy.stats

from pdo.reports.stats import (
    Estimate,
    column,
    fmt_estimate,
    improvement,
    improvement_sentence,
    iqm,
    performance_profile,
    profile_taus,
)

REPS = 300  # enough for the properties checked here; the report's default is 2000


def test_iqm_is_the_mean_of_the_middle_half():
    # 8 runs: 25% cut at each end leaves 3, 4, 5, 6 whatever the outliers
    assert iqm([7.0, 1.0, 100.0, 3.0, 5.0, -50.0, 4.0, 6.0], reps=REPS).value == pytest.approx(4.5)
    # a (seeds x tasks) matrix is trimmed as one flat sample, as the paper's IQM over runs and tasks
    scores = np.array([[0.3, 2.0], [1.5, 9.0], [0.1, 0.7], [4.0, 2.2], [1.1, 3.3]])
    assert iqm(scores, reps=REPS).value == pytest.approx(scipy.stats.trim_mean(scores.ravel(), 0.25))
    assert iqm(scores, reps=REPS).value == pytest.approx(np.mean([0.7, 1.1, 1.5, 2.0, 2.2, 3.3]))  # 10 - 2 * 2
    # below four seeds nothing is cut: the plain mean
    assert iqm([100.0, 110.0, 150.0], reps=REPS).value == pytest.approx(120.0)
    assert iqm([], reps=REPS).n == 0 and np.isnan(iqm([], reps=REPS).value)


def test_the_ci_brackets_the_iqm_and_lies_within_the_runs():
    runs = [3.1, 7.4, 2.2, 9.8, 5.5, 6.0, 4.7]
    estimate = iqm(runs, reps=REPS)
    assert estimate.n == 7
    assert min(runs) <= estimate.low < estimate.value < estimate.high <= max(runs)
    one = iqm([5.0], reps=REPS)  # one run: every resample is that run
    assert (one.value, one.low, one.high) == (5.0, 5.0, 5.0) and fmt_estimate(one) == "5.0"


def test_the_probability_of_improvement_has_its_closed_forms():
    pdo, baseline = [10.0, 12.0, 11.5], [3.0, 9.9, 1.0, 5.0]
    every = improvement(pdo, baseline, reps=REPS)  # every PDO run beats every baseline run, in every resample too
    assert (every.value, every.low, every.high, every.n, every.m) == (1.0, 1.0, 1.0, 3, 4)
    assert improvement(baseline, pdo, reps=REPS).value == 0.0
    same = improvement([4.0, 1.0, 7.0], [4.0, 1.0, 7.0], reps=REPS)  # identical scores: a coin toss
    assert same.value == 0.5 and same.low <= 0.5 <= same.high and same.low < same.high
    # all 3 x 2 pairs, a tie counting one half: 2 > 1; 3 > 1, 3 = 3; 4 > 1, 4 > 3 -> 4.5 / 6
    assert improvement([2.0, 3.0, 4.0], [1.0, 3.0], reps=REPS).value == pytest.approx(0.75)
    # every pair, not seeds paired by number (5 < 6 and 1 < 2: 0 of 2 seeds); 5 > 2 is one pair of 4
    assert improvement([5.0, 1.0], [6.0, 2.0], reps=REPS).value == pytest.approx(0.25)
    assert np.isnan(improvement([], [1.0], reps=REPS).value)
    with pytest.raises(ValueError, match="tasks"):
        improvement(np.ones((2, 2)), np.ones((2, 3)))


def test_estimates_are_seeded_and_leave_numpys_generator_as_they_found_it():
    runs = [3.1, 7.4, 2.2, 9.8, 5.5, 6.0, 4.7]
    np.random.seed(1)
    first = iqm(runs, reps=REPS), improvement(runs, runs[::-1][1:], reps=REPS)
    np.random.seed(2)  # the caller's state does not reach the estimates
    state = np.random.get_state()
    second = iqm(runs, reps=REPS), improvement(runs, runs[::-1][1:], reps=REPS)
    assert first == second
    after = np.random.get_state()
    assert after[0] == state[0] and np.array_equal(after[1], state[1]) and after[2:] == state[2:]
    # the seed is what fixes them: another one gives another CI
    assert iqm(runs, reps=REPS, seed=1) != first[0]


def test_the_profile_is_rliables_score_distribution():
    from rliable import library as rly

    scores = {"pdo": column([3.0, 7.5, 5.0, 9.0]), "pbt": column([1.0, 4.0, 6.5])}
    taus = profile_taus(scores.values(), points=21)
    # padded past both ends: every curve starts at 1 and ends at 0
    assert taus[0] < 1.0 and taus[-1] > 9.0 and len(taus) == 21
    profile = performance_profile(scores, taus, reps=REPS)
    assert profile.curves["pdo"][0] == profile.curves["pbt"][0] == 1.0
    assert profile.curves["pdo"][-1] == profile.curves["pbt"][-1] == 0.0
    tau = float(taus[10])  # 5.0 exactly: runs strictly above it
    assert tau == pytest.approx(5.0)
    assert profile.curves["pdo"][10] == 0.5 and profile.curves["pbt"][10] == pytest.approx(1 / 3)
    # the vectorised count is rliable's own (its np.vectorize over taus), bands included, seed for seed
    for name, matrix in scores.items():
        np.random.seed(0)
        theirs, bands = rly.create_performance_profile({name: matrix}, taus, reps=REPS)
        assert np.allclose(profile.curves[name], theirs[name])
        assert np.allclose(profile.low[name], bands[name][0]) and np.allclose(profile.high[name], bands[name][1])
        assert np.all(profile.low[name] <= profile.curves[name]) and np.all(profile.curves[name] <= profile.high[name])
    assert set(performance_profile({"pdo": column([1.0]), "none": column([])}, reps=REPS).curves) == {"pdo"}


def test_estimates_in_words():
    assert fmt_estimate(Estimate(117.5, 105.0, 130.0, 2)) == "117.5 [105.0, 130.0]"
    assert fmt_estimate(Estimate(float("nan"), float("nan"), float("nan"), 0)) == "–"
    assert (improvement_sentence("pdo", "pbt", Estimate(2 / 3, 1 / 3, 1.0, 2, 3))
            == "P(pdo > pbt) = 0.67 [0.33, 1.00] (rliable's probability of improvement, 95% CI, over all 2 x 3 "
               "pairs of runs)")
    assert improvement_sentence("pdo", "pbt", Estimate(float("nan"), float("nan"), float("nan"), 2, 0)) == (
        "P(pdo > pbt): not estimated (no finished run of pbt)")
