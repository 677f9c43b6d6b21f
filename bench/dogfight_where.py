"""Where a trained red pilot's episodes end: replay a checkpoint on seeded evaluation episodes.

    python bench/dogfight_where.py RUN_DIR [--checkpoint last] [--episodes 8] [--stochastic]

For each episode: how it ended, its length and eval return, the locks of each side, and red's and
blue's altitude, red's position and speed at the end (docs/dogfight.md uses it to find out why
the returns stay below zero). Seeds 1000, 1001, ...: not the run's own evaluation seeds, unless
``--eval-seeds``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
import yaml

import pdo.envs  # noqa: F401  (registers the dogfight)
from pdo.config.loader import config_from_mapping
from pdo.learner.factory import make_learner
from pdo.learner.state import checkpoint_file, load_checkpoint, load_learner_state
from pdo.records.run_dir import TrainDir

REMOVED = {"learner": ("device",), "logging": ("csv",)}  # fields older run configs still hold


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--checkpoint", default="last", help="last or best (RUN_DIR/checkpoints/NAME.*)")
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--eval-seeds", action="store_true",
                        help="replay the run's own evaluation episodes (its eval seeds) instead of seeds 1000, ...")
    parser.add_argument("--stochastic", action="store_true",
                        help="sample actions as in training (seeded), instead of the deterministic mean")
    args = parser.parse_args()
    raw = yaml.safe_load((args.run_dir / "config.yaml").read_text())
    for section, names in REMOVED.items():
        for name in names:
            raw.get(section, {}).pop(name, None)
    raw["env"]["num_envs"] = 1
    config = config_from_mapping(raw)
    learner = make_learner(config, 0)
    path = checkpoint_file(TrainDir(args.run_dir).checkpoints / f"{args.checkpoint}.safetensors")
    if path is None:
        raise SystemExit(f"{args.run_dir}/checkpoints holds no {args.checkpoint} checkpoint")
    load_learner_state(learner, load_checkpoint(path))
    env = gym.make(config.env.id, **(config.env.kwargs | config.env.eval_kwargs)).unwrapped
    first = config.seed_for("eval") if args.eval_seeds else 1000
    for episode in range(args.episodes):
        torch.manual_seed(first + episode)
        obs, _ = env.reset(seed=first + episode)
        done, steps, total, red_locks, blue_locks = False, 0, 0.0, 0, 0
        while not done:
            with torch.no_grad():
                normalized = torch.as_tensor(learner.obs_normalizer(obs[None]))
                if args.stochastic:
                    action, _ = learner.policy.sample(normalized)
                else:
                    action = learner.policy.deterministic_action(normalized)
            obs, reward, terminated, truncated, info = env.step(np.clip(action.numpy()[0], -1, 1))
            total, steps = total + reward, steps + 1
            red_locks, blue_locks = red_locks + info["red_locks_blue"], blue_locks + info["blue_locks_red"]
            done = terminated or truncated
        red, blue = env.kinematics()
        north, east = (round(v / 1000, 1) for v in red.position[:2])
        blue_north, blue_east = (round(v / 1000, 1) for v in blue.position[:2])
        print(f"seed {first + episode}: {info['termination']:>18} after {steps:4d} steps, return {total:7.1f}, "
              f"red locks {red_locks:4d}, blue locks {blue_locks:4d}; red at {red.altitude:5.0f} m, "
              f"({north}, {east}) km, {red.speed:3.0f} m/s; blue at {blue.altitude:5.0f} m, "
              f"({blue_north}, {blue_east}) km, {blue.speed:3.0f} m/s")


if __name__ == "__main__":
    main()
