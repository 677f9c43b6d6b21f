"""Learner state: everything exploitation copies survives the wire and a checkpoint file."""

import numpy as np
import pytest
import torch

from pdo.config import RunConfig
from pdo.learner.ppo import PPOLearner
from pdo.learner.state import learner_state, load_checkpoint, load_learner_state, save_checkpoint
from pdo.wire import protocol


def _config(hidden=(16, 16)):
    return RunConfig(
        method="ppo", population=1,
        env={"id": "Pendulum-v1", "num_envs": 2, "eval_episodes": 1},
        learner={"algo": "ppo", "ppo": {"num_steps": 32, "minibatch_size": 16, "update_epochs": 2,
                                        "hidden_sizes": list(hidden)}},
        budget={"env_steps_per_learner": 10_000},
    )


def _params(learner):
    return [p.detach().clone() for p in [*learner.policy.parameters(), *learner.value.parameters()]]


def test_copied_learner_makes_the_same_update():
    a, b = PPOLearner(_config(), seed=0), PPOLearner(_config(), seed=99)
    a.train_iteration()
    a.train_iteration()
    rollout = a.collect_rollout()
    info = protocol.EliteInfo(id="a", fitness=0.0)
    state = protocol.tensor_dict(learner_state(a))
    submission = protocol.AgentSubmission(request_id="r", info=info, state=state)
    wire = protocol.encode(submission)
    load_learner_state(b, protocol.numpy_dict(protocol.decode(wire).state))
    assert b.env_steps == a.env_steps and b.iteration == a.iteration
    np.testing.assert_array_equal(b.obs_normalizer.stats.mean, a.obs_normalizer.stats.mean)
    before = _params(a)
    a.update(rollout)
    b.update(rollout)
    assert any(not torch.equal(p0, p1) for p0, p1 in zip(before, _params(a), strict=True))
    for pa, pb in zip(_params(a), _params(b), strict=True):
        torch.testing.assert_close(pa, pb, rtol=0, atol=0)
    a.close()
    b.close()


def test_checkpoint_round_trip_and_mismatch_leaves_learner_unchanged(tmp_path):
    a = PPOLearner(_config(), seed=0)
    a.train_iteration()
    save_checkpoint(learner_state(a), tmp_path / "ckpt.safetensors")
    state = load_checkpoint(tmp_path / "ckpt.safetensors")
    for key, value in learner_state(a).items():
        if key != "rng.torch":
            np.testing.assert_array_equal(state[key], value)
    other = PPOLearner(_config(hidden=(8,)), seed=1)
    before = _params(other)
    with pytest.raises(ValueError, match="do not match"):
        load_learner_state(other, state)
    for p0, p1 in zip(before, _params(other), strict=True):
        assert torch.equal(p0, p1)
    a.close()
    other.close()


def test_ppg_state_carries_both_optimisers_and_improves_on_cartpole():
    from pdo.learner.ppg import PPGLearner

    config = RunConfig(
        method="ppg", population=1,
        env={"id": "CartPole-v1", "num_envs": 4, "eval_episodes": 5},
        learner={"algo": "ppg", "ppo": {"num_steps": 128, "minibatch_size": 128, "ent_coef": 0.01,
                                        "learning_rate": 2.5e-4},
                 "ppg": {"n_pi": 4, "epoch_pi": 2, "epoch_vf": 2, "epoch_aux": 2, "aux_minibatch_size": 256}},
        budget={"env_steps_per_learner": 30_000},
    )
    learner = PPGLearner(config, seed=0)
    before = learner.evaluate().fitness
    aux_phases = 0
    while learner.env_steps < 20_000:
        _, stats = learner.train_iteration()
        aux_phases += "aux_kl" in stats
    after = learner.evaluate().fitness
    assert aux_phases == learner.iteration // 4 and after > 150 and after > 5 * before, (before, after)
    state = learner_state(learner)
    assert any(k.startswith("aux_optim.") for k in state)
    copy = PPGLearner(config, seed=5)
    load_learner_state(copy, state)
    torch.testing.assert_close(copy.aux_optimizer.state_dict()["state"][0]["exp_avg"],
                               learner.aux_optimizer.state_dict()["state"][0]["exp_avg"])
    learner.close()
    copy.close()


def test_ppg_exploitation_drops_the_auxiliary_buffer_of_the_replaced_state():
    """The buffered states and returns were normalised by the replaced learner's statistics: the
    first auxiliary phase after exploitation uses only the rollouts collected since."""
    from pdo.learner.ppg import PPGLearner

    config = RunConfig(
        method="ppg", population=1,
        env={"id": "Pendulum-v1", "num_envs": 2, "eval_episodes": 1},
        learner={"algo": "ppg", "ppo": {"num_steps": 32, "minibatch_size": 16, "hidden_sizes": [16, 16]},
                 "ppg": {"n_pi": 3, "epoch_pi": 1, "epoch_vf": 1, "epoch_aux": 1, "aux_minibatch_size": 32}},
        budget={"env_steps_per_learner": 10_000},
    )
    learner, elite = PPGLearner(config, seed=0), PPGLearner(config, seed=1)
    learner.train_iteration()
    learner.train_iteration()  # two iterations buffered; the auxiliary phase is due after the third
    elite.train_iteration()
    load_learner_state(learner, learner_state(elite), exploit=True)
    seen = []
    phase = learner.auxiliary_phase

    def spy():
        seen.append(torch.cat(learner._aux_obs).clone())
        return phase()

    learner.auxiliary_phase = spy
    rollout, stats = learner.train_iteration()
    assert "aux_kl" in stats and len(seen) == 1
    torch.testing.assert_close(seen[0], rollout.flat()["obs"], rtol=0, atol=0)
    learner.close()
    elite.close()


@pytest.mark.parametrize("algo", ["ppo", "ppg"])
def test_a_loaded_state_above_max_log_std_is_projected_and_every_optimiser_keeps_the_bound(algo):
    """A state saved under the old in-forward clamp holds a log std a hair above the bound (0.002
    against 0): loading it brings it to the bound, and after that every optimiser's steps (PPG's
    auxiliary one too) end at or below it, while the gradient still moves it."""
    from pdo.learner.factory import make_learner

    config = RunConfig(
        method=algo, population=1, env={"id": "Pendulum-v1", "num_envs": 2, "eval_episodes": 1},
        learner={"algo": algo, "ppo": {"num_steps": 32, "minibatch_size": 16, "update_epochs": 2,
                                       "hidden_sizes": [16], "ent_coef": 0.5, "max_log_std": 0.0},
                 "ppg": {"n_pi": 1, "epoch_pi": 1, "epoch_vf": 1, "epoch_aux": 1, "aux_minibatch_size": 32}},
        budget={"env_steps_per_learner": 10_000},
    )
    learner = make_learner(config, seed=0)
    assert all(optimizer._optimizer_step_post_hooks for optimizer in learner.optimizers().values())
    state = learner_state(learner)
    state["policy.log_std"] = np.full_like(state["policy.log_std"], 0.002)
    load_learner_state(learner, state)
    assert torch.equal(learner.policy.log_std.detach(), torch.zeros(1))
    for _ in range(3):  # a strong entropy bonus pushes the log std up against the bound
        _, stats = learner.train_iteration()
        assert stats["log_std"] <= 0.0 and float(learner.policy.log_std.detach().max()) <= 0.0
        assert ("aux_kl" in stats) == (algo == "ppg")  # n_pi = 1: PPG's auxiliary Adam stepped too
    learner.close()


@pytest.mark.parametrize("algo", ["ppo", "ppg"])
@pytest.mark.parametrize("eps", [1e-8, 1e-5])
def test_every_optimiser_takes_the_configs_adam_epsilon(algo, eps):
    """learner.ppo.adam_eps: the learner's Adam and PPG's auxiliary one (pbrl: torch's 1e-8, ours by default 1e-5)."""
    from pdo.learner.factory import make_learner

    config = RunConfig(
        method=algo, population=1, env={"id": "Pendulum-v1", "num_envs": 2, "eval_episodes": 1},
        learner={"algo": algo, "ppo": {"num_steps": 32, "minibatch_size": 16, "hidden_sizes": [16], "adam_eps": eps}},
        budget={"env_steps_per_learner": 10_000},
    )
    learner = make_learner(config, seed=0)
    try:
        optimizers = learner.optimizers()
        assert len(optimizers) == (2 if algo == "ppg" else 1)
        assert all(group["eps"] == eps for o in optimizers.values() for group in o.param_groups)
    finally:
        learner.close()
