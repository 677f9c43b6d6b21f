"""How much exploration noise a dogfight pilot can fly with: the expert flying red against the expert
blue, with Gaussian noise of each std added to its four actions (then clipped to [-1, 1]), as a
Gaussian policy's samples are. Red's and blue's lock steps, the eval return and red's exits.

    python bench/dogfight_expert_noise.py [--stds 0 0.2 0.37 0.61 1.0] [--episodes 10] [--offensive 0] [--blue literal]

``--blue literal``: blue flies the paper's expert word for word, with the floor, ceiling and wall guards
(``expert: {rule: literal, literal_guards: true}``), against red's bank-to-turn expert.

The learner's training data come from its noisy samples; if the noise alone keeps even the expert
from holding a lock, the data hold few lock steps to learn from (issue 24: ``init_log_std``).
"""

from __future__ import annotations

import argparse

import numpy as np
from rich.console import Console
from rich.table import Table

from pdo.envs.dogfight.env import DogfightEnv
from pdo.envs.dogfight.expert import ExpertParams, expert_action


def noisy_expert_episode(std: float, seed: int, offensive_share: float = 0.0, blue: str = "bank_to_turn") -> dict:
    expert = {"rule": "literal", "literal_guards": True} if blue == "literal" else None
    env = DogfightEnv(reward_mode="eval", offensive_start_share=offensive_share, expert=expert)
    env.reset(seed=seed)
    rng, noise = np.random.default_rng(seed), np.random.default_rng(10_000 + seed)
    total, done, info = 0.0, False, {}
    while not done:
        action = np.asarray(expert_action(env.engagement, rng, env.arena.floor_m, env.arena.ceiling_m, ExpertParams(),
                                          env.arena.half_width_m), np.float64)
        _, reward, terminated, truncated, info = env.step(np.clip(action + std * noise.standard_normal(4), -1, 1))
        total += reward
        done = terminated or truncated
    return {"red_locks": info["red_lock_count"], "blue_locks": info["blue_lock_count"], "return": total,
            "red_out": info.get("termination") == "red_out_of_bounds"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stds", type=float, nargs="+", default=[0.0, 0.2, 0.37, 0.61, 1.0])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--offensive", type=float, default=0.0, help="share of offensive starts (red behind blue)")
    parser.add_argument("--blue", choices=("bank_to_turn", "literal"), default="bank_to_turn",
                        help="blue's rule: ours, or the paper's sentence as written (with the guards)")
    args = parser.parse_args()
    table = Table(title=f"the expert as red against the {args.blue} blue, with action noise "
                        f"({args.episodes} seeded episodes each)")
    for column in ("std", "log std", "red lock steps", "blue lock steps", "eval return", "red exits"):
        table.add_column(column, justify="right")
    for std in args.stds:
        episodes = [noisy_expert_episode(std, 1000 + i, args.offensive, args.blue) for i in range(args.episodes)]
        mean = {k: float(np.mean([e[k] for e in episodes])) for k in ("red_locks", "blue_locks", "return")}
        table.add_row(f"{std:.2f}", f"{np.log(std):.2f}" if std > 0 else "-", f"{mean['red_locks']:.1f}",
                      f"{mean['blue_locks']:.1f}", f"{mean['return']:.1f}",
                      f"{sum(e['red_out'] for e in episodes)} / {args.episodes}")
    Console().print(table)


if __name__ == "__main__":
    main()
