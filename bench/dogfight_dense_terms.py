"""The training reward's terms per step on scripted flights: what each one pays, next to the lock
reward it is meant to lead to (issue 24, item 2).

    python bench/dogfight_dense_terms.py [--episodes 5]

Each red pilot flies seeded episodes in the default env against the expert; every step records
the eval reward's lock term, the potential-based shaping (the default weights) and the dense terms
of ``DogfightEnv.dense_terms`` before their weights: attack (red pointing at blue, near it),
defend (blue pointing at red, near it: the env pays ``1 - defend`` as safety) and boundary (red
near a side of the arena). The table
gives each one's mean and mean absolute value per step, its value on the steps where red locks
blue, and its sum over an episode.
"""

from __future__ import annotations

import argparse

import numpy as np
from rich.console import Console
from rich.table import Table

from pdo.envs.dogfight.env import DogfightEnv
from pdo.envs.dogfight.expert import ExpertParams, expert_action
from pdo.envs.dogfight.pilots import constant_bank_turn, straight_and_level, uniform_random

TERMS = ("lock (eval)", "potential shaping", "attack", "defend", "boundary")


def red_pilot(name: str, env: DogfightEnv):
    red, _ = env.kinematics()
    if name == "bank-to-turn expert":
        params, arena = ExpertParams(), env.arena
        return lambda rng: expert_action(env.engagement, rng, arena.floor_m, arena.ceiling_m, params,
                                         arena.half_width_m)
    pilot = {"straight and level": straight_and_level(red.altitude),
             "45-degree turn": constant_bank_turn(red.altitude), "uniformly random": uniform_random}[name]
    return lambda rng: pilot(env.kinematics()[0], rng)


def episode_terms(red: str, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(steps x terms) values and the per-step red-locks mask of one seeded episode."""
    env = DogfightEnv(reward_mode="shaped")
    env.reset(seed=seed)
    pilot, rng = red_pilot(red, env), np.random.default_rng(seed)
    rows, locks, done = [], [], False
    while not done:
        _, _, terminated, truncated, info = env.step(pilot(rng))
        rows.append([info["eval_reward"] if info.get("termination") != "red_out_of_bounds" else
                     info["eval_reward"] - env.out_of_bounds_penalty, info["reward_shaping"],
                     *env.dense_terms(env.engagement)])
        locks.append(info["red_locks_blue"])
        done = terminated or truncated
    return np.asarray(rows), np.asarray(locks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=5)
    args = parser.parse_args()
    table = Table(title=f"Reward terms per step (unweighted dense terms), {args.episodes} seeded episodes per red")
    for column in ("red pilot", "term", "mean", "mean |.|", "on red's lock steps", "sum per episode"):
        table.add_column(column, justify="right")
    for red in ("bank-to-turn expert", "45-degree turn", "straight and level", "uniformly random"):
        episodes = [episode_terms(red, seed) for seed in range(args.episodes)]
        values = np.concatenate([v for v, _ in episodes])
        locks = np.concatenate([m for _, m in episodes])
        for i, term in enumerate(TERMS):
            on_lock = f"{values[locks, i].mean():.3f}" if locks.any() else "-"
            table.add_row(red if i == 0 else "", term, f"{values[:, i].mean():.4f}",
                          f"{np.abs(values[:, i]).mean():.4f}", on_lock, f"{values[:, i].sum() / args.episodes:.1f}")
    Console(width=160).print(table)


if __name__ == "__main__":
    main()
