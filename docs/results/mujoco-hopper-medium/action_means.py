"""How far outside Hopper's action box each run's best agents put their action means.

    python docs/results/mujoco-hopper-medium/action_means.py EXPERIMENT_DIR [--top 3 --steps 300]

For each finished run, the archive's ``--top`` agents each fly ``--steps`` steps of Hopper-v5 (seed 0,
deterministic, clipped actions as the evaluation flies them); on the states of its own flight, the
policy's Gaussian means are compared with the box [-1, 1]: the mean |mu| and the share of components
outside it. The env clips what lies outside, so two policies that differ only there act alike,
while the kernel of DvD and DSE-UCB (W2 on the means, as the authors' ``pdo/dse.py``) still counts
them apart.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from pdo.agent.policy import policy_from_state
from pdo.api import load_run


def outside_the_box(run_dir: Path, top: int, steps: int) -> list[tuple[float, float, float]]:
    record = load_run(run_dir)
    env = gym.make(record.config.env.id, **{**record.config.env.kwargs, **record.config.env.eval_kwargs})
    rows = []
    for elite in record.archive.top(top):
        policy, normalizer = policy_from_state(record.config, elite.agent["state"], env.observation_space,
                                               env.action_space)
        obs, _ = env.reset(seed=0)
        states = []
        for _ in range(steps):
            states.append(obs)
            with torch.no_grad():
                action = policy.deterministic_action(torch.as_tensor(normalizer(obs[None]), dtype=torch.float32))
            obs, _, terminated, truncated, _ = env.step(np.clip(action.numpy()[0], -1.0, 1.0))
            if terminated or truncated:
                obs, _ = env.reset()
        with torch.no_grad():
            means = policy.deterministic_action(torch.as_tensor(normalizer(np.array(states)), dtype=torch.float32))
        means = np.abs(means.numpy())
        rows.append((elite.fitness, float(means.mean()), float((means > 1.0).mean())))
    env.close()
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("experiment", type=Path)
    parser.add_argument("--top", type=int, default=3)
    parser.add_argument("--steps", type=int, default=300)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print("| run | agent fitness | mean abs(mu) | share of abs(mu) > 1 |")
    print("| --- | ---: | ---: | ---: |")
    for run_dir in sorted((args.experiment / "runs").iterdir()):
        if not (run_dir / "summary.json").exists():
            continue
        for fitness, mean, share in outside_the_box(run_dir, args.top, args.steps):
            print(f"| {run_dir.name} | {fitness:.1f} | {mean:.2f} | {share:.2f} |")


if __name__ == "__main__":
    main()
