"""What scripted red pilots score under the paper's evaluation reward, against each blue expert:
the scale on which a learned red's fitness is read.

    python bench/dogfight_scripted_scores.py [--episodes 10]

Unlike `bench/dogfight_expert.py` (which lifts the lock limit and widens the box to validate the
expert), every episode here runs in the default env with `reward_mode="eval"`: the paper's end
conditions and rewards (+1 per step red locks blue, -1 per step blue locks red, -1000 for red's
own exit), exactly what a learner's evaluation measures. Red pilots: straight and level, a
45-degree turn, uniformly random controls, and the bank-to-turn expert itself flying red (the
same rule as blue, from red's side, with blue's wall guard or without it: a competent pursuit
pilot, so the score an equal opponent gets).
"""

from __future__ import annotations

import argparse
import dataclasses
from collections import Counter

import numpy as np
from rich.console import Console
from rich.table import Table

from pdo.envs.dogfight.env import DogfightEnv
from pdo.envs.dogfight.expert import ExpertParams, expert_action
from pdo.envs.dogfight.pilots import constant_bank_turn, straight_and_level, uniform_random

BLUES = {"bank-to-turn (default)": {}, "bank-to-turn, no wall guard": {"wall_guard_m": 0.0},
         "literal + guards": {"rule": "literal", "literal_guards": True}}
REDS = ("straight and level", "constant-bank turn (45 deg)", "uniformly random", "bank-to-turn expert")


def red_pilot(name: str, env: DogfightEnv):
    red, _ = env.kinematics()
    if name == "bank-to-turn expert":
        params = dataclasses.replace(env.expert) if env.expert.rule == "bank_to_turn" else ExpertParams()
        arena = env.arena
        return lambda rng: expert_action(env.engagement, rng, arena.floor_m, arena.ceiling_m, params,
                                         arena.half_width_m)
    pilot = {"straight and level": straight_and_level(red.altitude),
             "constant-bank turn (45 deg)": constant_bank_turn(red.altitude),
             "uniformly random": uniform_random}[name]
    return lambda rng: pilot(env.kinematics()[0], rng)


def run_episode(red: str, blue: dict, seed: int) -> tuple[float, str, int, int]:
    """(eval return, termination, red's lock steps, blue's lock steps) of one seeded episode."""
    env = DogfightEnv(reward_mode="eval", expert=blue)
    env.reset(seed=seed)
    pilot, rng = red_pilot(red, env), np.random.default_rng(seed)
    total, done, info = 0.0, False, {}
    while not done:
        _, reward, terminated, truncated, info = env.step(pilot(rng))
        total += reward
        done = terminated or truncated
    return total, info["termination"], info["red_lock_count"], info["blue_lock_count"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10)
    args = parser.parse_args()
    table = Table(title=f"Scripted red pilots, eval reward, default env, {args.episodes} seeded episodes each")
    for column in ("blue", "red pilot", "return mean", "std", "min", "max", "red locks (mean)",
                   "blue locks (mean)", "endings"):
        table.add_column(column, justify="right")
    for blue_name, blue in BLUES.items():
        for red in REDS:
            results = [run_episode(red, blue, seed) for seed in range(args.episodes)]
            returns = np.array([r[0] for r in results])
            endings = Counter(r[1] for r in results)
            table.add_row(blue_name, red, f"{returns.mean():.1f}", f"{returns.std():.1f}", f"{returns.min():.0f}",
                          f"{returns.max():.0f}", f"{np.mean([r[2] for r in results]):.0f}",
                          f"{np.mean([r[3] for r in results]):.0f}",
                          ", ".join(f"{k} {v}" for k, v in sorted(endings.items())))
    Console(width=180).print(table)


if __name__ == "__main__":
    main()
