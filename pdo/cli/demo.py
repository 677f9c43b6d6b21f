"""``pdo-demo``: one auxiliary (diversity) phase of PDO on a real task, in one process.

M fresh policies are evaluated into a full fitness priority archive; the diversity phase
(:func:`pdo.diversifier.phase.diversify`, exactly what the diversifier worker runs) maximises
log det(beta K + (1 - beta) I) on states visited with random actions; the diversified agents
are evaluated the same way and enter the archive on merit only. The service (learners,
diversifier, archive over Zenoh) is ``pdo-coordinator``.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from pdo.agent.evaluation import evaluate_policy
from pdo.agent.layout import OBS_NORM, POLICY, key
from pdo.agent.normalization import ObservationNormalizer
from pdo.agent.policy import build_policy, policy_from_state
from pdo.algorithms.diversity import surrogate_logdet_bound
from pdo.archive_service import PriorityArchive
from pdo.config import RunConfig
from pdo.diversifier.phase import diversify


def collect_states(env: gym.Env, count: int, seed: int) -> np.ndarray:
    """``count`` raw observations visited with uniformly random actions."""
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    states = []
    while len(states) < count:
        states.append(np.asarray(obs, dtype=np.float32).ravel())
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            obs, _ = env.reset()
    return np.stack(states)


def fresh_agent(config: RunConfig, env: gym.Env, states: np.ndarray) -> dict[str, np.ndarray]:
    """A learner-state dict (policy weights and observation statistics) for an untrained agent."""
    policy = build_policy(config, env.observation_space, env.action_space, aux_value=config.learner.phasic)
    normalizer = ObservationNormalizer(env.observation_space.shape, config.learner.ppo.obs_clip)
    normalizer.stats.update(states)
    agent = {key(POLICY, k): v.detach().numpy().copy() for k, v in policy.state_dict().items()}
    agent |= {key(OBS_NORM, k): np.asarray(v) for k, v in normalizer.stats.state_dict().items()}
    return agent


def _archive_table(archive: PriorityArchive, title: str) -> Table:
    table = Table(title=title)
    for column in ("elite", "fitness", "origin"):
        table.add_column(column)
    for elite in archive.top(len(archive)):
        table.add_row(elite.id, f"{elite.fitness:.1f}", elite.origin)
    stats = archive.stats()
    table.caption = f"{stats.num_elites} elites, QD-score {stats.qd_score:.1f}, max fitness {stats.max_fitness:.1f}"
    return table


def run_demo(config: RunConfig, console: Console) -> dict[str, float]:
    torch.manual_seed(config.seed)
    env = gym.make(config.env.id, **config.env.kwargs)
    states = collect_states(env, 4 * config.diversity.states_per_batch, config.seed)
    m, seed = config.population, config.seed_for("eval")
    agents = [fresh_agent(config, env, states) for _ in range(m)]

    archive = PriorityArchive(capacity=m)  # full: a diversified agent must beat the worst to enter
    for i, agent in enumerate(agents):
        policy, normalizer = policy_from_state(config, agent, env.observation_space, env.action_space)
        fitness = evaluate_policy(config, policy, normalizer, None, seed).fitness
        archive.add(agent, fitness, elite_id=f"reward-{i}", origin="reward", learner=i)
    console.print(_archive_table(archive, f"Archive after evaluating {m} fresh agents on {config.env.id}"))

    started = time.perf_counter()
    rng = np.random.default_rng(config.seed)
    result = diversify(config, agents, states, env.observation_space, env.action_space, rng)
    table = Table(title=f"Diversity phase: log det(beta K + (1-beta) I), beta={config.diversity.beta}")
    for column in ("step", "log det"):
        table.add_column(column, justify="right")
    every = max(1, config.diversity.epochs // 10)
    for step, logdet in enumerate(result.logdets):  # each step on its own draw of states
        if step % every == 0 or step == len(result.logdets) - 1:
            table.add_row(str(step), f"{logdet:.4f}")
    bound = surrogate_logdet_bound(m, config.diversity.beta)
    table.caption = (f"on one draw of states: before {result.logdet_before:.4f}, after {result.logdet_after:.4f}; "
                     f"lemma's lower bound {bound:.4f}; {time.perf_counter() - started:.2f} s")
    console.print(table)

    inserted = 0
    for i, (agent, policy, normalizer) in enumerate(zip(result.states, result.policies, result.normalizers,
                                                        strict=True)):
        fitness = evaluate_policy(config, policy, normalizer, None, seed).fitness
        inserted += archive.add(agent, fitness, elite_id=f"diverse-{i}", origin="diversity")
    console.print(_archive_table(archive, f"Archive after the diversity phase ({inserted} of {m} entered on merit)"))
    env.close()
    return {"logdet_start": result.logdet_before, "logdet_end": result.logdet_after, "inserted": float(inserted)}


def demo_config(population: int, env_id: str, steps: int) -> RunConfig:
    """The embedded default: a Hopper-v5 population of 5 with the paper's diversity settings."""
    return RunConfig(
        run_id="demo",
        population=population,
        env={"id": env_id, "num_envs": 1, "eval_episodes": 2},
        diversity={"learning_rate": 1e-3, "include_std": True, "epochs": steps},
    )


EPILOG = """\
M fresh policies are evaluated into a full fitness priority archive; the diversity phase
(pdo.diversifier.phase.diversify, exactly what the diversifier worker runs) maximises
log det(beta K + (1 - beta) I) on states visited with random actions; the diversified agents
are evaluated the same way and enter the archive on merit only. The service (learners,
diversifier, archive over Zenoh) is pdo run.

examples:
  pdo demo                                   the embedded default: Hopper-v5, M = 5
  pdo demo --env Pendulum-v1 --population 3 --steps 10 --set diversity.learning_rate=0.01
  pdo demo configs/smoke/pdo-pendulum.yaml"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``pdo demo``."""
    from .args import add_config_arguments

    parser.epilog = EPILOG
    add_config_arguments(parser, optional=True, default_help="the embedded demo, set by --env, --population, --steps")
    parser.add_argument("--config", dest="config_option", help=argparse.SUPPRESS)  # the old spelling
    parser.add_argument("--env", default="Hopper-v5",
                        help="Gymnasium id for the embedded default (default: %(default)s)")
    parser.add_argument("--population", type=int, default=5, help="M for the embedded default (default: %(default)s)")
    parser.add_argument("--steps", type=int, default=200,
                        help="diversity gradient steps for the embedded default (default: %(default)s)")


def command(args: argparse.Namespace) -> int:
    """``pdo demo``: one diversity phase; fails when it does not increase the determinant."""
    from .args import config_from_args

    torch.set_num_threads(1)
    args.config = args.config or args.config_option
    config = config_from_args(args, default=demo_config(args.population, args.env, args.steps))
    from pdo.config.user_packages import check_task

    try:
        check_task(config.env)  # env.packages imported; a missing env or descriptor refused by name
    except ValueError as exc:
        raise SystemExit(f"pdo demo: {exc}") from None
    result = run_demo(config, Console())
    if result["logdet_end"] <= result["logdet_start"]:
        raise SystemExit("the diversity phase did not increase the determinant")
    return 0


if __name__ == "__main__":  # python -m pdo.cli.demo: `pdo demo`
    from .app import demo_alias

    raise SystemExit(demo_alias())
