"""The embedded default run of ``pdo-coordinator``: real PDO on Hopper-v5, sized for 2 cores."""

from __future__ import annotations

from pdo.config import RunConfig


def default_config() -> RunConfig:
    """M = 2 PPO learners (4 envs each), a priority archive of 6, one diversifier, 80k steps each."""
    return RunConfig(
        run_id="pdo-default",
        method="pdo",
        population=2,
        env={"id": "Hopper-v5", "num_envs": 4, "eval_episodes": 3},
        learner={"algo": "ppo", "eval_interval": 2,
                 "ppo": {"num_steps": 256, "minibatch_size": 64, "update_epochs": 5}},
        archive={"kind": "priority", "capacity": 6},
        diversity={"epochs": 5, "include_std": False, "learning_rate": 1e-3},
        exploitation={"start_steps": 8_000},  # then every round, as the public code
        budget={"env_steps_per_learner": 80_000},
        logging={"output_dir": "runs", "snapshot_interval_s": 10},
    )
