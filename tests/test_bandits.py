"""The lambda bandits on fixed reward sequences, against hand-worked counts and scores."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pdo.algorithms.bandits import UCB1, LambdaSchedule, ThompsonSampling, make_bandit


def test_thompson_warms_up_uniformly_for_five_updates_then_follows_its_posteriors():
    bandit = ThompsonSampling([0.0, 0.5], np.random.default_rng(0))
    assert bandit.value == 0.0  # arm 0 before any update
    picks = []
    for reward in (1, 0, 1, 1, 0):  # the warm-up: uniform picks whatever the rewards
        bandit.update(reward)
        picks.append(bandit.choose())
    assert set(picks) <= {0.0, 0.5}
    assert bandit.updates == 5
    assert int(bandit.alpha.sum() + bandit.beta.sum()) == 2 + 2 + 5  # priors + one count per update
    # now the posterior decides: make arm 1 certain and arm 0 hopeless
    bandit.alpha[:] = [1, 10_000]
    bandit.beta[:] = [10_000, 1]
    assert all(bandit.choose() == 0.5 for _ in range(50))
    bandit.update(False)  # arm 1 in use: its beta count grows, not alpha
    assert (bandit.alpha.tolist(), bandit.beta.tolist()) == ([1, 10_000], [10_000, 2])


def test_thompson_counts_rewards_on_the_arm_in_use():
    bandit = ThompsonSampling([0.0, 0.5, 1.0], np.random.default_rng(3))
    bandit.arm = 2
    bandit.update(True)
    bandit.update(True)
    bandit.update(False)
    assert (bandit.alpha.tolist(), bandit.beta.tolist()) == ([1, 1, 3], [1, 1, 2])


def test_thompson_warm_up_picks_are_uniform():
    bandit = ThompsonSampling([0.0, 0.5], np.random.default_rng(7), warmup=10**9)
    counts = np.bincount([bandit.arms.index(bandit.choose()) for _ in range(4000)], minlength=2)
    assert abs(counts[0] - 2000) < 150


def test_ucb_tries_each_arm_twice_in_a_shuffled_order_then_scores_by_hand():
    bandit = UCB1([0.0, 0.5], np.random.default_rng(1))
    assert sorted(bandit.warmup_order) == [0, 0, 1, 1]
    assert bandit.arm == 0  # before any update
    for reward in (0, 1, 1):  # after update n, entry n of the warm-up list (entry 0 never, as the authors' code)
        bandit.update(reward)
        assert bandit.choose() == bandit.arms[bandit.warmup_order[bandit.updates]]
    bandit.update(1)
    bandit.choose()
    pulls, wins = bandit.pulls.tolist(), bandit.rewards.tolist()
    assert sum(pulls) == 4 and sum(wins) == 3
    expected = [(w / p if p else 0.0) + (math.sqrt(2 * math.log(4) / p) if p else math.inf)
                for w, p in zip(wins, pulls, strict=True)]
    assert bandit.scores() == pytest.approx(expected)
    assert bandit.arm == int(np.argmax(expected))


def test_ucb_hand_worked_choice_after_the_warm_up():
    bandit = UCB1([0.0, 0.5], np.random.default_rng(0))
    bandit.updates, bandit.pulls[:], bandit.rewards[:] = 4, [2, 2], [1, 2]
    # 0.5 + sqrt(2 ln 4 / 2) = 1.6774 against 1 + 1.1774 = 2.1774
    assert bandit.scores() == pytest.approx([0.5 + math.sqrt(math.log(4)), 1.0 + math.sqrt(math.log(4))])
    assert bandit.choose() == 0.5
    bandit.pulls[:], bandit.rewards[:] = [1, 9], [1, 9]  # the rarely pulled arm's bonus wins a tie of means
    bandit.updates = 10
    assert bandit.choose() == 0.0
    bandit.pulls[:], bandit.rewards[:] = [5, 5], [2, 2]  # a tie: the lowest index, as numpy's argmax
    assert bandit.choose() == 0.0


def test_ucb_c_scales_the_bonus_and_changes_the_choice():
    """bandit.ucb_c: mean + c sqrt(2 ln n / n_arm); 1 is the authors' (the hand-worked case above)."""
    arms, rng = [0.0, 0.5], np.random.default_rng(0)
    for c, choice in ((1.0, 0.0), (0.5, 0.5), (3.0, 0.0)):  # at 1: 1.517 against 1.509
        bandit = make_bandit("ucb", arms, rng, ucb_c=c)
        bandit.updates, bandit.pulls[:], bandit.rewards[:] = 10, [2, 8], [0, 6]
        # means 0 and 0.75; bonuses c sqrt(2 ln 10 / 2) = 1.517 c and c sqrt(2 ln 10 / 8) = 0.759 c
        expected = [c * math.sqrt(math.log(10)), 0.75 + c * math.sqrt(math.log(10) / 4)]
        assert bandit.scores() == pytest.approx(expected)
        assert bandit.choose() == choice, c  # a larger c favours the arm pulled less
    assert make_bandit("ucb", arms, rng).c == 1.0
    for bad in (0.0, -1.0, math.inf):
        with pytest.raises(ValueError, match="UCB constant"):
            UCB1(arms, rng, bad)


def test_lambda_is_zero_until_the_second_round_and_rewarded_by_the_best_fitness_gain():
    schedule = LambdaSchedule(ThompsonSampling([0.0, 0.5], np.random.default_rng(2)))
    assert schedule.round([1.0, 3.0]) == 0.0 and schedule.bandit.updates == 0
    schedule.round([5.0, 2.0])  # best 5 > 3: reward 1
    schedule.round([4.0, 4.5])  # best 4.5 < 5: reward 0
    schedule.round([4.5, 1.0])  # equal is not better: reward 0
    bandit = schedule.bandit
    assert bandit.updates == 3 and int(bandit.alpha.sum()) == 2 + 1 and int(bandit.beta.sum()) == 2 + 2
    with pytest.raises(ValueError, match="finite"):
        schedule.round([float("nan"), 1.0])
    assert bandit.updates == 3  # bad input changes nothing


@given(st.lists(st.booleans(), min_size=1, max_size=60), st.integers(0, 2**32 - 1),
       st.sampled_from(["thompson", "ucb"]))
def test_bandits_always_pick_one_of_their_arms_and_count_every_update(rewards, seed, algorithm):
    arms = [0.0, 0.25, 0.5]
    bandit = make_bandit(algorithm, arms, np.random.default_rng(seed))
    for reward in rewards:
        bandit.update(reward)
        assert bandit.choose() in arms
    assert bandit.updates == len(rewards)
    if algorithm == "ucb":
        assert int(bandit.pulls.sum()) == len(rewards) and int(bandit.rewards.sum()) == sum(rewards)
    else:
        assert int(bandit.alpha.sum() - 3) == sum(rewards) and int(bandit.beta.sum() - 3) == len(rewards) - sum(rewards)


def test_a_bandit_without_arms_or_of_an_unknown_kind_is_refused():
    with pytest.raises(ValueError, match="at least one arm"):
        ThompsonSampling([], np.random.default_rng(0))
    with pytest.raises(ValueError, match="unknown bandit"):
        make_bandit("egreedy", [0.0], np.random.default_rng(0))
