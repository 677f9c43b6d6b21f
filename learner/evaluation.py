"""The paper's evaluation of one policy: mean return of deterministic episodes, plus the task's
behaviour descriptor, on a fresh env (``env.kwargs`` updated by ``env.eval_kwargs``) with the
observation statistics frozen. Used by the learners and by the diversifier."""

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


@dataclass
class Evaluation:
    fitness: float  # mean return over the episodes
    descriptor: np.ndarray | None
    returns: list[float]
    lengths: list[int]
    endings: list[str] = field(default_factory=list)  # info["termination"] per episode, where the env says

    def ending_counts(self) -> dict[str, int]:
        """How many episodes ended each way (e.g. ``{"time_limit": 3, "red_out_of_bounds": 7}``)."""
        return dict(Counter(self.endings))


def env_action(action: torch.Tensor, space: gym.Space) -> np.ndarray:
    """Policy output -> env action (Box actions clipped to the bounds)."""
    if isinstance(space, gym.spaces.Discrete):
        return action.numpy()
    return np.clip(action.numpy(), space.low, space.high)


@torch.no_grad()
def evaluate_policy(config: RunConfig, policy, obs_normalizer: ObservationNormalizer, episodes: int | None,
                    seed: int, wrap: Callable[[gym.Env], gym.Env] | None = None) -> Evaluation:
    """``wrap``: a wrapper around the env that watches the episodes (``pdo evaluate``'s video and
    Tacview recorders) without changing them."""
    episodes = episodes or config.env.eval_episodes
    env = gym.make(config.env.id, **(config.env.kwargs | config.env.eval_kwargs))
    if wrap is not None:
        env = wrap(env)
    records = []
    for episode in range(episodes):
        raw, info = env.reset(seed=seed + episode)
        actions, total, done = [], 0.0, False
        while not done:
            obs = torch.as_tensor(obs_normalizer(raw[None]))
            action = env_action(policy.deterministic_action(obs), env.action_space)[0]
            raw, reward, terminated, truncated, info = env.step(action)
            actions.append(action)
            total += float(reward)
            done = terminated or truncated
        records.append(EpisodeRecord(np.asarray(actions), info, len(actions), total))
    env.close()
    descriptor = None
    if config.env.descriptor is not None:
        describe = get_descriptor(config.env.descriptor)
        descriptor = np.mean([describe(r) for r in records], axis=0)
    returns = [r.total_return for r in records]
    endings = [str(r.final_info["termination"]) for r in records if "termination" in r.final_info]
    return Evaluation(float(np.mean(returns)), descriptor, returns, [r.length for r in records], endings)
