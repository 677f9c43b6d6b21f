"""The annealed log-std bound (issue 24): a linear schedule of the projection's bound, never a clamp in the
forward pass, so the log std keeps its gradient and can fall below the bound."""

import pytest
import torch
from pydantic import ValidationError

from pdo.config import PPOConfig, RunConfig
from pdo.learner.log_std_bound import log_std_bound
from pdo.learner.ppo import PPOLearner


def test_the_bound_moves_linearly_then_holds():
    ppo = PPOConfig(max_log_std=-0.5, max_log_std_final=-1.5, max_log_std_anneal_steps=1000)
    assert [log_std_bound(ppo, s, budget=10**6) for s in (0, 250, 500, 1000, 5000)] == \
        pytest.approx([-0.5, -0.75, -1.0, -1.5, -1.5])
    over_budget = PPOConfig(max_log_std=0.0, max_log_std_final=-2.0)
    assert log_std_bound(over_budget, 300, budget=600) == pytest.approx(-1.0)  # the budget is the default span
    assert log_std_bound(PPOConfig(max_log_std=0.0), 10**9, budget=10) == 0.0
    assert log_std_bound(PPOConfig(), 10, budget=10) is None


def test_a_final_bound_needs_a_starting_one():
    with pytest.raises(ValidationError, match="max_log_std_final needs max_log_std"):
        PPOConfig(max_log_std_final=-1.0)


def _learner(**ppo) -> PPOLearner:
    config = RunConfig(method="ppo", population=1, env={"id": "Pendulum-v1", "num_envs": 2, "eval_episodes": 1},
                       learner={"algo": "ppo", "ppo": {"num_steps": 16, "minibatch_size": 32, "update_epochs": 1,
                                                       "ent_coef": 0.05, "init_log_std": 0.0, **ppo}},
                       budget={"env_steps_per_learner": 192})
    return PPOLearner(config, seed=0)


def test_a_learner_follows_the_falling_bound():
    torch.set_num_threads(1)
    # the entropy bonus pushes the log std up, so it sits at whatever the bound is
    learner = _learner(max_log_std=0.0, max_log_std_final=-1.0, max_log_std_anneal_steps=96)
    seen = []
    while learner.env_steps < 192:
        learner.train_iteration()
        seen.append((learner.env_steps, learner.policy.max_log_std, learner.policy.log_std.detach().clone()))
    for steps, bound, log_std in seen:
        assert bound == pytest.approx(max(-1.0, -(steps - 32) / 96)), steps  # set before each iteration's steps
        assert (log_std <= bound + 1e-6).all() and (log_std > bound - 0.05).all()
    assert seen[-1][1] == pytest.approx(-1.0)
    learner.close()
