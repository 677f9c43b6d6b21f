"""Issue 25's gradient-ratio table: |lambda grad det| / |(1 - lambda) grad L_PPO| over the actor, per method
config at lambda 0.5, under pooled (before) and the config's normaliser (after), for a fresh, a partly
separated and a trained-like population (pdo/algorithms/term_strength.py; the floor is
1/sqrt(minibatch steps per round)).

    OMP_NUM_THREADS=1 .venv/bin/python bench/joint_term_ratio.py
"""

from __future__ import annotations

import statistics
from pathlib import Path

import torch

from pdo.agent.nets import GaussianPolicy
from pdo.algorithms.term_strength import ratio_floor, term_strength, trained_like
from pdo.api import resolve_config

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = [("mujoco/hopper-dvd.yaml", 11, 3), ("mujoco/hopper-dse-ucb.yaml", 11, 3), ("dogfight/dvd.yaml", 38, 4),
           ("dogfight/dse-ucb.yaml", 38, 4), ("dogfight/edo-cs.yaml", 38, 4)]
GAINS = {"fresh": None, "offsets ~0.2": 0.5, "trained-like ~0.37": 0.75}


def main() -> None:
    print("| config | floor | population | mean offset | pooled (before) | per_state (after) |")
    print("| --- | ---: | --- | ---: | ---: | ---: |")
    for name, obs_dim, action_dim in CONFIGS:
        config = resolve_config(ROOT / "configs" / name)
        ppo, learner, div = config.learner.ppo, config.learner, config.diversity
        epochs = learner.ppg.epoch_pi if learner.algo == "ppg" else ppo.update_epochs
        floor = ratio_floor(config.env.num_envs * ppo.num_steps, ppo.minibatch_size, epochs, learner.eval_interval)
        for label, gain in GAINS.items():
            torch.manual_seed(0)
            policies = [GaussianPolicy(obs_dim, action_dim, ppo.hidden_sizes, ppo.activation, ppo.init_log_std)
                        for _ in range(5)]
            if gain is not None:
                trained_like(policies, gain, 1)
            obs = torch.randn(256, obs_dim)
            cells = []
            for normalization in ("pooled", div.normalization):
                s = term_strength(policies, obs, 0.5, div.beta, normalization=normalization,
                                  include_std=div.include_std, ent_coef=ppo.ent_coef)
                cells.append(f"{statistics.median(s.ratios):.2g}")
            print(f"| {name} | {floor:.3f} | {label} | {s.mean_offset:.3f} | {cells[0]} | {cells[1]} |")


if __name__ == "__main__":
    main()
