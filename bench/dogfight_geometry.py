"""Where a trained red pilot's time goes: the engagement geometry over a checkpoint's deterministic
evaluation episodes (range, red's and blue's antenna train angles, speeds, lock steps).

    python bench/dogfight_geometry.py RUN_DIR CHECKPOINT [--episodes 4] [--literal]

``--literal``: against the paper's expert word for word (with its guards) instead of the run's.
Issue 24: seed 2's final learner against our expert spends 4.4% of its time with blue within 10
degrees of its nose, at a median range of 1.6 km and half blue's speed.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
import yaml

import pdo.envs  # noqa: F401  (registers the dogfight)
from pdo.config.loader import config_from_mapping
from pdo.learner.factory import make_learner
from pdo.learner.state import load_checkpoint, load_learner_state


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--literal", action="store_true")
    args = parser.parse_args()
    raw = yaml.safe_load((args.run_dir / "config.yaml").read_text())
    raw["env"]["num_envs"] = 1
    config = config_from_mapping(raw)
    learner = make_learner(config, 0)
    load_learner_state(learner, load_checkpoint(args.checkpoint))
    extra = {"expert": {"rule": "literal", "literal_guards": True}} if args.literal else {}
    env = gym.make(config.env.id, **(config.env.kwargs | config.env.eval_kwargs | extra)).unwrapped
    rows = []
    for episode in range(args.episodes):
        obs, _ = env.reset(seed=config.seed_for("eval") + episode)
        done = False
        while not done:
            with torch.no_grad():
                action = learner.policy.deterministic_action(torch.as_tensor(learner.obs_normalizer(obs[None])))
            obs, _, terminated, truncated, info = env.step(np.clip(action.numpy()[0], -1, 1))
            e = env.engagement
            rows.append((e.range_m, math.degrees(e.ata), math.degrees(e.threat_ata), e.own.speed, e.other.speed))
            done = terminated or truncated
        print(f"episode {episode}: {info.get('termination')}, red locks {info['red_lock_count']}, "
              f"blue locks {info['blue_lock_count']}")
    x = np.array(rows, float)
    distance, ata, threat = x[:, 0], x[:, 1], x[:, 2]

    def share(mask: np.ndarray) -> str:
        return f"{100 * mask.mean():.1f}%"

    print(f"{len(x)} steps: range < 1 km {share(distance < 1000)}, < 3 km {share(distance < 3000)}")
    print(f"red's ATA < 10 deg {share(ata < 10)}, < 30 {share(ata < 30)}; blue's ATA < 10 deg {share(threat < 10)}")
    print(f"in lock range with red's ATA < 30 deg {share((distance < 1000) & (ata < 30))}")
    print(f"medians: range {np.median(distance):.0f} m, red's ATA {np.median(ata):.0f} deg, blue's "
          f"{np.median(threat):.0f} deg, speeds red {np.median(x[:, 3]):.0f} / blue {np.median(x[:, 4]):.0f} m/s")


if __name__ == "__main__":
    main()
