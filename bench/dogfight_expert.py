"""The expert validated: over seeded episodes against three scripted red pilots, how long blue
locks red, how long red locks blue, and whether blue (or red) crashes.

    python bench/dogfight_expert.py [--episodes 10] [--rule bank_to_turn|literal [--guards]]

Episodes run to the paper's end conditions with two changes, so that the share of locked steps
over the full 3000 steps shows: the lock limit is lifted (the default env ends an episode once
red has been locked for 1000 steps) and the horizontal box is widened to +-200 km (a red that
flies straight at 250-350 m/s leaves the default +-20 km box within about a minute).
"""

from __future__ import annotations

import argparse

import numpy as np
from rich.console import Console
from rich.table import Table

from pdo.envs.dogfight.env import DogfightEnv
from pdo.envs.dogfight.pilots import constant_bank_turn, straight_and_level, uniform_random


def run_episode(pilot_name: str, seed: int, max_steps: int, expert: dict | None = None) -> dict:
    env = DogfightEnv(reward_mode="eval", lock_limit=10**6, max_steps=max_steps, half_width_m=200_000.0,
                      expert=expert)
    env.reset(seed=seed)
    red, _ = env.kinematics()
    pilot = {"straight and level": straight_and_level(red.altitude),
             "constant-bank turn (45 deg)": constant_bank_turn(red.altitude),
             "uniformly random": uniform_random}[pilot_name]
    rng = np.random.default_rng(seed)
    steps = blue_locks = red_locks = 0
    info = {}
    done = False
    while not done:
        red, _ = env.kinematics()
        _, _, terminated, truncated, info = env.step(pilot(red, rng))
        steps += 1
        blue_locks += info["blue_locks_red"]
        red_locks += info["red_locks_blue"]
        done = terminated or truncated
    return {"steps": steps, "blue_locks": blue_locks, "red_locks": red_locks, "end": info["termination"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--max-steps", type=int, default=3000)
    parser.add_argument("--rule", default="bank_to_turn", choices=("bank_to_turn", "literal"),
                        help="the expert's rule (ExpertParams.rule)")
    parser.add_argument("--guards", action="store_true", help="the literal rule with the floor and ceiling guards")
    args = parser.parse_args()
    expert = {"rule": args.rule, "literal_guards": args.guards}
    name = args.rule + (" + guards" if args.guards else "")
    table = Table(title=f"Blue expert ({name}) vs scripted red, {args.episodes} seeded episodes each (10 Hz steps)",
                  expand=True)
    for column in ("red pilot", "episode steps (mean)", "blue locks red: steps (mean)", "share of episode",
                   "red locks blue (mean)", "blue crashes / out", "red crashes / out"):
        table.add_column(column, justify="right")
    for pilot in ("straight and level", "constant-bank turn (45 deg)", "uniformly random"):
        results = [run_episode(pilot, seed, args.max_steps, expert) for seed in range(args.episodes)]
        steps = np.mean([r["steps"] for r in results])
        locks = np.mean([r["blue_locks"] for r in results])
        share = np.mean([r["blue_locks"] / r["steps"] for r in results])
        table.add_row(pilot, f"{steps:.0f}", f"{locks:.0f}", f"{share:.0%}",
                      f"{np.mean([r['red_locks'] for r in results]):.0f}",
                      str(sum(r["end"] == "blue_out_of_bounds" for r in results)),
                      str(sum(r["end"] == "red_out_of_bounds" for r in results)))
    Console().print(table)


if __name__ == "__main__":
    main()
