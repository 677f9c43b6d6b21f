"""PDO's diversity phase on one archive snapshot with each objective (issue 25): the authors'
per-state normalisation with det against pooled normalisation with log det.

    python bench/pdo_phase_objectives.py RUN_DIR [--seeds 0 1 2] [--states 1024]

Reads the run's archive (snapshot plus journal), takes its top M elites (M = the run's population),
and runs :func:`pdo.diversifier.phase.diversify` (what the diversifier worker runs) on them with
each objective, from the same seed and the same states. The states are visited by the best elite's
deterministic policy (the diversifier's are the learners' rollouts; these stand in for them). For
each output: the mean pairwise action distance before and after the phase (on the phase's own
yardstick draw), the gradient norm of its first step, the evaluation return (the run's evaluation,
its seeds), the descriptor shift from its parent's stored descriptor, and whether it enters a copy
of the archive on merit.
"""

from __future__ import annotations

import argparse
import copy
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from rich.console import Console
from rich.table import Table

import pdo.envs  # noqa: F401  (registers the dogfight)
from pdo.agent.evaluation import evaluate_policy
from pdo.agent.policy import policy_from_state
from pdo.api import load_run
from pdo.config import RunConfig
from pdo.diversifier.phase import diversify

ARMS = {"per_state + det (the authors')": ("per_state", "det"), "pooled + log det": ("pooled", "logdet")}


def policy_states(config: RunConfig, agent: dict, count: int, seed: int) -> np.ndarray:
    """``count`` raw observations visited by ``agent``'s deterministic policy."""
    env = gym.make(config.env.id, **(config.env.kwargs | config.env.eval_kwargs))
    policy, normalizer = policy_from_state(config, agent, env.observation_space, env.action_space)
    obs, _ = env.reset(seed=seed)
    states = []
    while len(states) < count:
        states.append(np.asarray(obs, np.float32).ravel())
        with torch.no_grad():
            action = policy.deterministic_action(torch.as_tensor(normalizer(obs[None]), dtype=torch.float32))
        obs, _, terminated, truncated, _ = env.step(action.numpy()[0])
        if terminated or truncated:
            obs, _ = env.reset()
    env.close()
    return np.stack(states)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--states", type=int, default=1024)
    args = parser.parse_args()
    torch.set_num_threads(1)
    run = load_run(args.run_dir)
    config, archive = run.config, run.archive
    m = config.population
    elites = sorted(archive.elites(), key=lambda e: e.fitness, reverse=True)[:m]
    agents = [{k: np.asarray(v) for k, v in e.agent["state"].items()} for e in elites]
    env = gym.make(config.env.id, **config.env.kwargs)
    states = policy_states(config, agents[0], args.states, config.seed)
    console = Console()
    table = Table(title=f"{args.run_dir}: one phase on the top {m} of {len(archive)} elites "
                        f"(fitness {', '.join(f'{e.fitness:.1f}' for e in elites)})")
    for column in ("objective", "seed", "action distance before -> after", "first step grad norm",
                   "outputs' return", "descriptor shift", "inserted"):
        table.add_column(column, justify="right")
    for name, (normalization, objective) in ARMS.items():
        div = config.diversity.model_copy(update={"normalization": normalization, "objective": objective})
        arm = config.model_copy(update={"diversity": div})
        for seed in args.seeds:
            torch.manual_seed(seed)
            result = diversify(arm, agents, states, env.observation_space, env.action_space,
                               np.random.default_rng(seed))
            trial, returns, shifts, inserted = copy.deepcopy(archive), [], [], 0
            for i, (parent, state, policy, normalizer) in enumerate(zip(
                    elites, result.states, result.policies, result.normalizers, strict=True)):
                evaluation = evaluate_policy(arm, policy, normalizer, None, config.seed_for("eval"))
                returns.append(evaluation.fitness)
                descriptor = None if evaluation.descriptor is None else np.asarray(evaluation.descriptor)
                if descriptor is not None and parent.descriptor is not None:
                    shifts.append(float(np.linalg.norm(descriptor - np.asarray(parent.descriptor))))
                inserted += trial.add({"state": state}, evaluation.fitness, descriptor, elite_id=f"d{seed}-{i}",
                                      origin="diversity")
            shift = f"{np.mean(shifts):.4f}" if shifts else "- (no descriptors)"
            table.add_row(name, str(seed), f"{result.distance_before:.4f} -> {result.distance_after:.4f}",
                          f"{result.grad_norms[0]:.3g}", ", ".join(f"{r:.1f}" for r in returns), shift,
                          f"{inserted} of {m}")
    env.close()
    console.print(table)


if __name__ == "__main__":
    main()
