"""The bandits that pick DvD's diversity weight lambda, as the authors' code runs them (``dse/bandit.py``).

Both are updated once per evaluation round with a binary reward (1 when the population's best
fitness of the round beats the previous round's) and then asked for the next arm. ``updates``
counts the updates, which is what both warm-ups count (not the picks):

* :class:`ThompsonSampling` (DvD): Beta(1, 1) priors; while fewer than ``warmup`` (5) updates
  have been made, a uniform arm; after that the argmax of one Beta(alpha, beta) sample per arm
  (ties: the lowest index, numpy's argmax).
* :class:`UCB1` (DSE-UCB, EDO-CS): a warm-up list holding every arm twice, shuffled once at
  construction; the pick after update ``n`` is entry ``n`` of that list while ``n`` < its length,
  then the argmax of ``mean_reward + c sqrt(2 ln n / n_arm)`` (ties: the lowest index); ``c`` is
  ``bandit.ucb_c``, 1 in the authors' code (``est = alpha / t + sqrt(2 log(choices) / t)``). As in
  the authors' code, entry 0 is never used: the first arm in use is arm 0, before any update.

Pure: numpy only, every draw from the ``rng`` given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def _check_arms(arms: list[float]) -> list[float]:
    if not arms:
        raise ValueError("a bandit needs at least one arm")
    return [float(a) for a in arms]


@dataclass
class ThompsonSampling:
    arms: list[float]
    rng: np.random.Generator
    warmup: int = 5
    alpha: np.ndarray = field(init=False)
    beta: np.ndarray = field(init=False)
    arm: int = 0
    updates: int = 0

    def __post_init__(self) -> None:
        self.arms = _check_arms(self.arms)
        self.alpha = np.ones(len(self.arms), np.int64)
        self.beta = np.ones(len(self.arms), np.int64)

    @property
    def value(self) -> float:
        return self.arms[self.arm]

    def update(self, reward: bool) -> None:
        """The arm in use gets alpha += r, beta += 1 - r."""
        self.updates += 1
        if reward:
            self.alpha[self.arm] += 1
        else:
            self.beta[self.arm] += 1

    def choose(self) -> float:
        if self.updates < self.warmup:
            self.arm = int(self.rng.integers(len(self.arms)))
        else:
            self.arm = int(np.argmax(self.rng.beta(self.alpha, self.beta)))
        return self.value

    def state(self) -> dict:
        return {"algorithm": "thompson", "arm": self.arm, "lambda": self.value, "updates": self.updates,
                "alpha": self.alpha.tolist(), "beta": self.beta.tolist()}


@dataclass
class UCB1:
    arms: list[float]
    rng: np.random.Generator
    c: float = 1.0  # the exploration bonus's factor (bandit.ucb_c)
    rewards: np.ndarray = field(init=False)
    pulls: np.ndarray = field(init=False)
    warmup_order: list[int] = field(init=False)
    arm: int = 0
    updates: int = 0

    def __post_init__(self) -> None:
        self.arms = _check_arms(self.arms)
        if not (math.isfinite(self.c) and self.c > 0):
            raise ValueError(f"the UCB constant must be finite and positive, got {self.c}")
        self.rewards = np.zeros(len(self.arms), np.int64)
        self.pulls = np.zeros(len(self.arms), np.int64)
        order = np.repeat(np.arange(len(self.arms)), 2)
        self.rng.shuffle(order)
        self.warmup_order = [int(a) for a in order]

    @property
    def value(self) -> float:
        return self.arms[self.arm]

    def update(self, reward: bool) -> None:
        self.updates += 1
        self.pulls[self.arm] += 1
        self.rewards[self.arm] += int(bool(reward))

    def scores(self) -> np.ndarray:
        """mean reward + c sqrt(2 ln n / n_arm); an arm never pulled scores +inf."""
        with np.errstate(divide="ignore", invalid="ignore"):
            means = np.where(self.pulls > 0, self.rewards / np.maximum(self.pulls, 1), 0.0)
            bonus = np.where(self.pulls > 0,
                             self.c * np.sqrt(2 * math.log(max(self.updates, 1)) / np.maximum(self.pulls, 1)), np.inf)
        return means + bonus

    def choose(self) -> float:
        if self.updates < len(self.warmup_order):
            self.arm = self.warmup_order[self.updates]
        else:
            self.arm = int(np.argmax(self.scores()))
        return self.value

    def state(self) -> dict:
        return {"algorithm": "ucb", "arm": self.arm, "lambda": self.value, "updates": self.updates,
                "pulls": self.pulls.tolist(), "rewards": self.rewards.tolist()}


Bandit = ThompsonSampling | UCB1


def make_bandit(algorithm: str, arms: list[float], rng: np.random.Generator, ucb_c: float = 1.0) -> Bandit:
    """``ucb_c``: UCB's bonus factor (Thompson sampling has none)."""
    if algorithm == "thompson":
        return ThompsonSampling(arms, rng)
    if algorithm == "ucb":
        return UCB1(arms, rng, ucb_c)
    raise ValueError(f"unknown bandit {algorithm!r}; expected thompson or ucb")


@dataclass
class LambdaSchedule:
    """DvD's lambda over evaluation rounds: 0 until the second round; from then on, each round
    rewards the bandit with (best fitness of the round > the previous round's) and draws the next."""

    bandit: Bandit
    value: float = 0.0
    last_best: float | None = None

    def round(self, fitnesses: list[float]) -> float:
        """One evaluation round of the population; returns lambda for the training that follows."""
        if not fitnesses or not all(math.isfinite(f) for f in fitnesses):
            raise ValueError("a round needs the finite fitness of every learner")
        best = max(fitnesses)
        if self.last_best is not None:
            self.bandit.update(best - self.last_best > 0)
            self.value = self.bandit.choose()
        self.last_best = best
        return self.value
