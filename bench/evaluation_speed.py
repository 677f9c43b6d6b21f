"""Evaluation's speed: the episodes side by side (one forward per step for all of them, what
``evaluate_policy`` does) against one after another with a batch of one (what it did before),
same policy, same seeds, same run.

    python bench/evaluation_speed.py [--configs configs/dogfight/ppo.yaml configs/mujoco/hopper-ppo.yaml]

Both play the same episodes (up to the 1e-7 differences of a batch-of-one forward, which can end
an episode a step earlier or later), so the ratio of env steps per second is the speed-up.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import torch
from rich.console import Console
from rich.table import Table

from pdo.agent.evaluation import env_action, evaluate_policy
from pdo.config.loader import load_config
from pdo.learner.factory import make_learner


@torch.no_grad()
def one_after_another(config, policy, normalizer, episodes: int, seed: int) -> int:
    """The evaluation loop as it was: one env, one episode at a time, a forward of one row."""
    env = gym.make(config.env.id, **(config.env.kwargs | config.env.eval_kwargs))
    steps = 0
    for episode in range(episodes):
        raw, _ = env.reset(seed=seed + episode)
        done = False
        while not done:
            action = env_action(policy.deterministic_action(torch.as_tensor(normalizer(raw[None]))),
                                env.action_space)[0]
            raw, _, terminated, truncated, _ = env.step(action)
            steps += 1
            done = terminated or truncated
    env.close()
    return steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", nargs="+", default=["configs/dogfight/ppo.yaml", "configs/mujoco/hopper-ppo.yaml"])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(1)
    table = Table(title=f"Evaluation, {args.episodes} episodes, best of {args.repeats}, one thread")
    for column in ("config", "env steps", "one after another, batch 1 (baseline) steps/s",
                   "side by side steps/s", "ratio"):
        table.add_column(column, justify="right")
    for path in args.configs:
        config = load_config(path)
        learner = make_learner(config, seed=0)
        learner.train_iteration()  # a policy that has moved from its initialisation, real statistics
        policy, normalizer, seed = learner.policy, learner.obs_normalizer, config.seed_for("eval")
        base, new, steps = [], [], 0
        for _ in range(args.repeats):
            start = time.perf_counter()
            base_steps = one_after_another(config, policy, normalizer, args.episodes, seed)
            base.append(base_steps / (time.perf_counter() - start))
            start = time.perf_counter()
            steps = sum(evaluate_policy(config, policy, normalizer, args.episodes, seed).lengths)
            new.append(steps / (time.perf_counter() - start))
        learner.close()
        table.add_row(path, f"{steps} ({base_steps})", f"{max(base):.0f}", f"{max(new):.0f}",
                      f"{max(new) / max(base):.2f}")
    Console().print(table)


if __name__ == "__main__":
    main()
