"""The paper's evaluation of one policy: mean return of deterministic episodes, plus the task's
behaviour descriptor, on fresh envs (``env.kwargs`` updated by ``env.eval_kwargs``) with the
observation statistics frozen. Used by the learners and by the diversifier.

The episodes run side by side, one env each, with one policy forward per step for all of them.
The forward always has ``episodes`` rows, one per episode (a finished episode's row holds zeros),
because a row of a fixed-shape matmul does not depend on the other rows while a batch of one takes
another kernel (differences of 1e-7, which a 1,000-step MuJoCo episode amplifies). So the episodes
played together and the ones played alone (``wrap``: a recorder watches one env) are the same
episodes, bit for bit (tests/test_evaluation_vectorized.py)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
import torch

from pdo.config import RunConfig
from pdo.envs.descriptors import EpisodeRecord, get_descriptor

from .normalization import ObservationNormalizer

#: at most this many episodes (and envs) at once; more play in further groups of the same width
MAX_TOGETHER = 16


@dataclass
class Evaluation:
    fitness: float  # mean return over the episodes
    descriptor: np.ndarray | None
    returns: list[float]
    lengths: list[int]
    endings: list[str] = field(default_factory=list)  # info["termination"] per episode, where the env says
    #: the mean over the episodes of each integer ``*_count`` of the final info (the dogfight's
    #: ``red_lock_count`` and ``blue_lock_count``: lock steps), where the env reports them
    counters: dict[str, float] = field(default_factory=dict)

    def ending_counts(self) -> dict[str, int]:
        """How many episodes ended each way (e.g. ``{"time_limit": 3, "red_out_of_bounds": 7}``)."""
        return dict(Counter(self.endings))


def episode_counters(final_infos: list[dict]) -> dict[str, float]:
    """Mean of every integer ``*_count`` entry that all the final infos hold (bools are not counts)."""
    if not final_infos:
        return {}
    names = set.intersection(*(set(info) for info in final_infos))
    counters = {}
    for name in sorted(names):
        values = [info[name] for info in final_infos]
        if name.endswith("_count") and all(isinstance(v, int | np.integer) and not isinstance(v, bool)
                                           for v in values):
            counters[name] = float(np.mean(values))
    return counters


def env_action(action: torch.Tensor, space: gym.Space) -> np.ndarray:
    """Policy output -> env action (Box actions clipped to the bounds)."""
    if isinstance(space, gym.spaces.Discrete):
        return action.numpy()
    return np.clip(action.numpy(), space.low, space.high)


def _actions(policy, obs_normalizer: ObservationNormalizer, rows: np.ndarray, space: gym.Space) -> np.ndarray:
    return env_action(policy.deterministic_action(torch.as_tensor(obs_normalizer(rows))), space)


def _play_together(envs: list[gym.Env], width: int, policy, obs_normalizer: ObservationNormalizer,
                   seed: int) -> list[EpisodeRecord]:
    """Episode ``seed + i`` on ``envs[i]`` in row i of a ``width``-row forward; all step at once
    until the last one ends."""
    firsts = [env.reset(seed=seed + i)[0] for i, env in enumerate(envs)]
    rows = np.zeros((width, *np.shape(firsts[0])), np.asarray(firsts[0]).dtype)
    rows[:len(envs)] = firsts
    live = list(range(len(envs)))
    actions: list[list[np.ndarray]] = [[] for _ in envs]
    totals, finals = [0.0] * len(envs), [{}] * len(envs)
    while live:
        chosen = _actions(policy, obs_normalizer, rows, envs[0].action_space)
        for i in list(live):
            raw, reward, terminated, truncated, info = envs[i].step(chosen[i])
            actions[i].append(chosen[i])
            totals[i] += float(reward)
            rows[i] = raw
            if terminated or truncated:
                finals[i] = info
                rows[i] = 0
                live.remove(i)
    return [EpisodeRecord(np.asarray(a), f, len(a), t) for a, f, t in zip(actions, finals, totals, strict=True)]


def _play_alone(env: gym.Env, index: int, width: int, policy, obs_normalizer: ObservationNormalizer,
                seed: int) -> EpisodeRecord:
    """Episode ``index`` by itself, in the row it has when played together (``index % width``)."""
    raw, info = env.reset(seed=seed + index)
    rows = np.zeros((width, *np.shape(raw)), np.asarray(raw).dtype)
    row = index % width
    actions, total, done = [], 0.0, False
    while not done:
        rows[row] = raw
        action = _actions(policy, obs_normalizer, rows, env.action_space)[row]
        raw, reward, terminated, truncated, info = env.step(action)
        actions.append(action)
        total += float(reward)
        done = terminated or truncated
    return EpisodeRecord(np.asarray(actions), info, len(actions), total)


@torch.no_grad()
def evaluate_policy(config: RunConfig, policy, obs_normalizer: ObservationNormalizer, episodes: int | None,
                    seed: int, wrap: Callable[[gym.Env], gym.Env] | None = None) -> Evaluation:
    """``wrap``: a wrapper around the env that watches the episodes (``pdo evaluate``'s video and
    Tacview recorders) without changing them; with it the episodes play one after another."""
    episodes = episodes or config.env.eval_episodes
    kwargs = config.env.kwargs | config.env.eval_kwargs
    width = min(episodes, MAX_TOGETHER)
    records: list[EpisodeRecord] = []
    if wrap is None:
        for first in range(0, episodes, width):
            envs = [gym.make(config.env.id, **kwargs) for _ in range(min(width, episodes - first))]
            try:
                records += _play_together(envs, width, policy, obs_normalizer, seed + first)
            finally:
                for env in envs:
                    env.close()
    else:
        env = wrap(gym.make(config.env.id, **kwargs))
        try:
            records = [_play_alone(env, i, width, policy, obs_normalizer, seed) for i in range(episodes)]
        finally:
            env.close()
    descriptor = None
    if config.env.descriptor is not None:
        describe = get_descriptor(config.env.descriptor)
        descriptor = np.mean([describe(r) for r in records], axis=0)
    returns = [r.total_return for r in records]
    endings = [str(r.final_info["termination"]) for r in records if "termination" in r.final_info]
    return Evaluation(float(np.mean(returns)), descriptor, returns, [r.length for r in records], endings,
                      episode_counters([r.final_info for r in records]))
