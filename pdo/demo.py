"""``pdo-demo``: one auxiliary (diversity) phase of PDO on a real task, end to end in one process.

It builds a population of M fresh policies, collects states from the task with random actions,
evaluates every agent (deterministic episodes) into a fitness priority archive, runs the
diversity phase (maximise log det(beta K + (1 - beta) I) by Adam), evaluates the diversified
agents and lets them into the archive on merit only. It prints the determinant per step and
the archive before and after. The whole service (learners, diversifier, archive over Zenoh)
builds on exactly these pieces.
"""

from __future__ import annotations

import argparse
import copy
import time

import gymnasium as gym
import numpy as np
import torch
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from .config import RunConfig
from .config_loader import load_config
from .diversity import population_kernel, surrogate_logdet, surrogate_logdet_bound
from .nets import CategoricalPolicy, GaussianPolicy, population_outputs


def _make_policy(config: RunConfig, env: gym.Env) -> GaussianPolicy | CategoricalPolicy:
    obs_dim = int(np.prod(env.observation_space.shape))
    ppo = config.learner.ppo
    if isinstance(env.action_space, gym.spaces.Discrete):
        return CategoricalPolicy(obs_dim, int(env.action_space.n), ppo.hidden_sizes, ppo.activation)
    return GaussianPolicy(
        obs_dim, int(np.prod(env.action_space.shape)), ppo.hidden_sizes, ppo.activation, ppo.init_log_std
    )


def collect_states(env: gym.Env, count: int, seed: int) -> np.ndarray:
    """``count`` observations visited with uniformly random actions."""
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    states = []
    while len(states) < count:
        states.append(np.asarray(obs, dtype=np.float32).ravel())
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            obs, _ = env.reset()
    return np.stack(states)


def evaluate(policy, env: gym.Env, episodes: int, seed: int, mean: np.ndarray, std: np.ndarray) -> float:
    """Mean undiscounted return of deterministic actions, observations normalised by (mean, std)."""
    returns = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        total, done = 0.0, False
        while not done:
            x = torch.as_tensor((np.asarray(obs, np.float32).ravel() - mean) / std)
            with torch.no_grad():
                action = policy.deterministic_action(x).numpy()
            if isinstance(env.action_space, gym.spaces.Box):
                action = np.clip(action, env.action_space.low, env.action_space.high)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return float(np.mean(returns))


def diversity_phase(policies, states: torch.Tensor, config: RunConfig, steps: int, rng: np.random.Generator):
    """Adam on ``-log det`` of the surrogate kernel; yields (step, logdet, mean similarity)."""
    div = config.diversity
    params = [p for policy in policies for p in policy.parameters()]
    optimiser = torch.optim.Adam(params, lr=div.learning_rate)
    for step in range(steps + 1):
        batch = states[rng.choice(len(states), size=min(div.states_per_batch, len(states)), replace=False)]
        outputs = population_outputs(policies, batch)
        if policies[0].discrete:
            kernel = population_kernel("jsd", probs=outputs)
        else:
            kernel = population_kernel("w2", means=outputs[0], stds=outputs[1], include_std=div.include_std)
        logdet = surrogate_logdet(kernel, div.beta)
        off_diagonal = kernel[~torch.eye(len(policies), dtype=torch.bool)]
        yield step, logdet.item(), (off_diagonal.mean().item() if off_diagonal.numel() else 1.0)
        if step == steps:
            break
        optimiser.zero_grad()
        (-logdet).backward()
        optimiser.step()


def _archive_table(archive, title: str) -> Table:
    table = Table(title=title)
    for column in ("elite", "fitness", "origin"):
        table.add_column(column)
    for elite in archive.top(len(archive)):
        table.add_row(elite.id, f"{elite.fitness:.1f}", elite.origin)
    stats = archive.stats()
    table.caption = (
        f"{stats.num_elites} elites, QD-score {stats.qd_score:.1f}, max fitness {stats.max_fitness:.1f}"
    )
    return table


def run_demo(config: RunConfig, steps: int, console: Console) -> dict[str, float]:
    from .archive_service import PriorityArchive  # the archive role's pure core

    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    env = gym.make(config.env.id, **config.env.kwargs)
    m = config.population
    states_np = collect_states(env, 4 * config.diversity.states_per_batch, config.seed)
    mean, std = states_np.mean(0), states_np.std(0) + 1e-8  # one shared normaliser for the demo
    states = torch.as_tensor((states_np - mean) / std)
    policies = [_make_policy(config, env) for _ in range(m)]
    episodes = config.env.eval_episodes

    archive = PriorityArchive(capacity=m)  # full: a diversified agent must beat the worst to enter
    for i, policy in enumerate(policies):
        fitness = evaluate(policy, env, episodes, config.seed, mean, std)
        archive.add(copy.deepcopy(policy), fitness, elite_id=f"reward-{i}", origin="reward", learner=i)
    console.print(_archive_table(archive, f"Archive after evaluating {m} fresh agents on {config.env.id}"))

    bound = surrogate_logdet_bound(m, config.diversity.beta)
    table = Table(title=f"Diversity phase: log det(beta K + (1-beta) I), beta={config.diversity.beta}")
    for column in ("step", "log det", "mean similarity"):
        table.add_column(column, justify="right")
    started = time.perf_counter()
    history = []
    with Progress(console=console, transient=True) as progress:
        task = progress.add_task("maximising the surrogate determinant", total=steps + 1)
        for step, logdet, similarity in diversity_phase(policies, states, config, steps, rng):
            history.append(logdet)
            if step % max(1, steps // 10) == 0 or step == steps:
                table.add_row(str(step), f"{logdet:.4f}", f"{similarity:.4f}")
            progress.advance(task)
    table.caption = f"lemma's lower bound {bound:.4f}; {time.perf_counter() - started:.2f} s"
    console.print(table)

    inserted = 0
    for i, policy in enumerate(policies):
        fitness = evaluate(policy, env, episodes, config.seed, mean, std)
        inserted += archive.add(policy, fitness, elite_id=f"diverse-{i}", origin="diversity", learner=None)
    title = f"Archive after the diversity phase ({inserted} of {m} entered on merit)"
    console.print(_archive_table(archive, title))
    env.close()
    return {"logdet_start": history[0], "logdet_end": history[-1], "inserted": float(inserted)}


def demo_config(population: int, env_id: str) -> RunConfig:
    """The embedded default: a Hopper-v5 population of 5 with the paper's diversity settings."""
    return RunConfig(
        run_id="demo",
        population=population,
        env={"id": env_id, "num_envs": 1, "eval_episodes": 2},
        diversity={"learning_rate": 1e-3, "include_std": True},
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="pdo-demo", description=__doc__.splitlines()[0])
    parser.add_argument("--config", help="a run config file (default: the embedded Hopper-v5 demo)")
    parser.add_argument("--env", default="Hopper-v5", help="Gymnasium id for the embedded default")
    parser.add_argument("--population", type=int, default=5, help="M for the embedded default")
    parser.add_argument("--steps", type=int, default=200, help="diversity gradient steps")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    if args.config:
        config = load_config(args.config, args.set)
    else:
        from .config_loader import apply_overrides, config_from_mapping

        base = demo_config(args.population, args.env).model_dump(mode="json")
        config = config_from_mapping(apply_overrides(base, args.set), source="embedded default")
    result = run_demo(config, args.steps, Console())
    if result["logdet_end"] <= result["logdet_start"]:
        raise SystemExit("the diversity phase did not increase the determinant")


if __name__ == "__main__":
    main()
