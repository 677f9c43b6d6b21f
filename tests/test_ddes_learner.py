"""DDES learner (learner/ddes_learner.py): the PPO minibatch loss plus the DDES term, its buffer, alpha and runs."""

from pathlib import Path

import numpy as np
import pytest
import torch

import pdo
from pdo.config import RunConfig
from pdo.config.loader import load_config
from pdo.learner import ddes_learner
from pdo.learner.ddes_learner import DDESLearner, DDESPPGLearner
from pdo.learner.factory import make_learner
from pdo.learner.ppg import PPGLearner
from pdo.learner.ppo import DIAGNOSTICS, PPOLearner
from pdo.learner.state import learner_state, load_checkpoint, load_learner_state, save_checkpoint

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke" / "ddes-hopper.yaml"


@pytest.fixture(autouse=True)
def _one_thread():
    """Tiny nets: a second thread only contends for the cores."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _config(ddes=None, env="Pendulum-v1", num_envs=2, num_steps=32, minibatch=64, epochs=1, ppg=None,
            **ppo) -> RunConfig:
    return RunConfig(
        method="ddes", population=1, diversity={"enabled": False},
        env={"id": env, "num_envs": num_envs, "eval_episodes": 1},
        learner={"algo": "ddes", "ddes": ddes or {}, "ppg": ppg or {},
                 "ppo": {"num_steps": num_steps, "minibatch_size": minibatch, "update_epochs": epochs,
                         "hidden_sizes": [16, 16], **ppo}},
        budget={"env_steps_per_learner": 100_000},
    )


def _jitter(module: torch.nn.Module, scale: float = 0.3, seed: int = 5) -> None:
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.add_(scale * torch.randn(p.shape, generator=generator))


def _kl_by_hand(policy, prior, obs: torch.Tensor) -> torch.Tensor:
    """Mean over states of KL(N(m, s^2) || N(m', s'^2)), written out per action dimension."""
    m, s = policy(obs)
    with torch.no_grad():
        mp, sp = prior(obs)
    return (torch.log(sp / s) + (s**2 + (m - mp) ** 2) / (2 * sp**2) - 0.5).sum(-1).mean()


def _params(learner):
    return [*learner.policy.parameters(), *learner.value.parameters()]


def test_factory_builds_a_ddes_learner():
    learner = make_learner(_config(), seed=0)
    assert isinstance(learner, DDESLearner) and not isinstance(learner, PPGLearner)
    learner.close()
    on_ppg = make_learner(_config({"base": "ppg"}), seed=0)
    assert isinstance(on_ppg, DDESPPGLearner) and isinstance(on_ppg, PPGLearner)
    assert on_ppg.policy.aux_head is not None and set(on_ppg.optimizers()) == {"optim", "aux_optim"}
    on_ppg.close()


@pytest.mark.parametrize("task", ["hopper", "walker2d", "ant", "humanoid"])
def test_the_mujoco_ddes_configs_train_ppg_as_the_paper(task):
    """'PPG for all parallel learners': DDES on the MuJoCo base's PPG settings."""
    config = load_config(ROOT / "configs" / "mujoco" / f"{task}-ddes.yaml")
    base = load_config(ROOT / "configs" / "mujoco" / f"{task}-pdo.yaml")
    assert config.learner.algo == "ddes" and config.learner.ddes.base == "ppg" and config.learner.phasic
    assert config.learner.ppg == base.learner.ppg and config.learner.ppo == base.learner.ppo


def test_on_ppg_the_term_joins_the_policy_phase_only(monkeypatch):
    """PPG's policy phase steps on its clipped objective plus the hand-written KL term; its value
    epochs and auxiliary phase do not call the term (one call per policy minibatch)."""
    alpha, epoch_pi = 0.7, 2
    ppg = {"n_pi": 1, "epoch_pi": epoch_pi, "epoch_vf": 1, "epoch_aux": 1, "aux_minibatch_size": 64}
    learner = DDESPPGLearner(_config({"initial_alpha": alpha, "base": "ppg"}, ppg=ppg), seed=0)
    learner.train_iteration()
    prior = learner.buffer[0].policy
    _jitter(learner.policy)
    rollout = learner.collect_rollout()
    calls, steps = [], []
    real = ddes_learner.ddes_loss
    monkeypatch.setattr(ddes_learner, "ddes_loss", lambda *a, **k: calls.append(1) or real(*a, **k))

    def spy(loss, optimizer=None):  # each step's gradient and optimiser; the weights stay as they are
        steps.append((torch.autograd.grad(loss, _params(learner), allow_unused=True), optimizer))

    learner._step = spy
    stats = learner.update(rollout)
    # epoch_pi policy steps (one full-batch minibatch each), one value step, one auxiliary step
    assert len(calls) == epoch_pi and len(steps) == epoch_pi + 2
    assert [o is learner.aux_optimizer for _, o in steps] == [False] * (epoch_pi + 1) + [True]
    data = rollout.flat()
    policy_loss, _ = PPOLearner._ppo_loss(learner, data, with_value=False)
    term = -alpha * _kl_by_hand(learner.policy, prior, data["obs"])
    expected = torch.autograd.grad(policy_loss + term, _params(learner), retain_graph=True, allow_unused=True)
    for got, want in zip(steps[0][0], expected, strict=True):
        if want is None:
            assert got is None or float(got.abs().max()) == 0
        else:
            torch.testing.assert_close(got, want, rtol=1e-4, atol=1e-6)
    assert stats["ddes_distance"] == pytest.approx(float(term.detach()) / -alpha, rel=1e-5)
    assert "aux_kl" in stats and stats["ddes_priors"] == 2
    learner.close()


def test_minibatch_gradient_is_ppo_plus_the_hand_written_kl_term():
    """One full-batch step after one iteration: the buffer holds the (then jittered) policy's copy."""
    alpha = 0.7
    learner = DDESLearner(_config({"initial_alpha": alpha}), seed=0)
    learner.train_iteration()
    prior = learner.buffer[0].policy
    assert len(learner.buffer) == 1 and learner.scaling.alpha == alpha  # no prior yet: alpha not adapted
    _jitter(learner.policy)  # at the prior itself the KL's gradient would vanish
    rollout = learner.collect_rollout()
    seen = []

    def spy(loss, optimizer=None):  # record the step's gradient, leave the weights as they are
        seen.append(torch.autograd.grad(loss, _params(learner)))

    learner._step = spy
    stats = learner.update(rollout)
    assert len(seen) == 1 and stats["ddes_alpha"] == alpha
    data = rollout.flat()  # the only minibatch is all of it, shuffled: the means do not change
    ppo_loss, _ = PPOLearner._ppo_loss(learner, data)
    term = -alpha * _kl_by_hand(learner.policy, prior, data["obs"])
    expected = torch.autograd.grad(ppo_loss + term, _params(learner), retain_graph=True)
    ppo_only = torch.autograd.grad(ppo_loss, learner.policy.parameters())
    for got, want in zip(seen[0], expected, strict=True):
        torch.testing.assert_close(got, want, rtol=1e-4, atol=1e-6)
    assert max(float((g - p).abs().max()) for g, p in zip(seen[0], ppo_only, strict=False)) > 1e-3
    assert stats["ddes_distance"] == pytest.approx(float(term.detach()) / -alpha, rel=1e-5)
    learner.close()


def test_buffer_fills_per_iteration_and_evicts_the_oldest():
    learner = DDESLearner(_config({"buffer_size": 3}), seed=0)
    assert len(learner.buffer) == 0
    sizes = []
    for _ in range(5):
        _, stats = learner.train_iteration()
        sizes.append(len(learner.buffer))
        assert stats["ddes_priors"] == sizes[-1] and set(DIAGNOSTICS) < set(stats)
    assert sizes == [1, 2, 3, 3, 3]
    assert [p.iteration for p in learner.buffer] == [2, 3, 4]
    # the newest prior is a frozen copy of the policy the last update left
    for mine, stored in zip(learner.policy.parameters(), learner.buffer[-1].policy.parameters(), strict=True):
        assert torch.equal(mine, stored) and mine is not stored and not stored.requires_grad
    learner.close()
    every_other = DDESLearner(_config({"buffer_size": 3, "refresh_interval": 2}), seed=0)
    for _ in range(5):
        every_other.train_iteration()
    assert [p.iteration for p in every_other.buffer] == [0, 2, 4]
    every_other.close()


def test_state_replaced_clears_the_buffer_and_the_last_return():
    learner, elite = DDESLearner(_config(num_steps=100), seed=0), DDESLearner(_config(), seed=1)
    for _ in range(3):
        learner.train_iteration()  # Pendulum's 200-step episodes end in the second rollout
    assert len(learner.buffer) == 3 and learner.performance is not None
    alpha = learner.scaling.alpha
    load_learner_state(learner, learner_state(elite), exploit=True)
    assert len(learner.buffer) == 0 and learner.performance is None and learner.scaling.alpha == alpha
    _, stats = learner.train_iteration()
    assert np.isnan(stats["ddes_distance"]) and len(learner.buffer) == 1  # no term until a new prior
    learner.close()
    elite.close()


@pytest.mark.parametrize("factor", [0.5, 2.0])
def test_distance_based_alpha_follows_the_measured_distance(factor):
    """delta below the measured distance shrinks alpha, above it grows it; the distance by hand."""
    ddes = {"initial_alpha": 0.2, "grow": 1.5, "shrink": 0.5}
    learner = DDESLearner(_config(ddes), seed=0)
    learner.train_iteration()
    _jitter(learner.policy, 0.1)
    rollout = learner.collect_rollout()
    with torch.no_grad():  # one epoch of one minibatch: the distance is taken before the only step
        distance = float(_kl_by_hand(learner.policy, learner.buffer[0].policy, rollout.flat()["obs"]))
    assert distance > 1e-3
    learner.scaling.delta = factor * distance
    stats = learner.update(rollout)
    assert stats["ddes_distance"] == pytest.approx(distance, rel=1e-5)
    assert learner.scaling.alpha == pytest.approx(0.2 * (1.5 if factor > 1 else 0.5), rel=1e-12)
    learner.close()


def test_reactive_alpha_ranks_the_priors_returns():
    """Priors carry the mean return of the episodes ended in their rollout (the last known one
    when none ended); none is stored before a return is known."""
    learner = DDESLearner(_config({"alpha_mode": "reactive"}, num_steps=100), seed=0)
    returns, stats = [], []
    for _ in range(5):
        rollout, stat = learner.train_iteration()
        returns.append(rollout.episode_returns)
        stats.append(stat)
    assert [len(r) for r in returns] == [0, 2, 0, 2, 0]
    assert [p.iteration for p in learner.buffer] == [1, 2, 3, 4]
    first, second = np.mean(returns[1]), np.mean(returns[3])
    assert learner.buffer.performances() == pytest.approx([first, first, second, second], rel=1e-12)
    assert np.isnan(stats[1]["ddes_alpha"]) and stats[2]["ddes_alpha"] == 0.5  # one return: no ranking
    # the fifth update saw priors [first, first, second]: alpha_i = 1 - (P_i - P_min) / (P_max - P_min)
    low, high = min(first, second), max(first, second)
    by_hand = [1 - (p - low) / (high - low) for p in (first, first, second)]
    assert stats[4]["ddes_alpha"] == pytest.approx(np.mean(by_hand), rel=1e-12)
    learner.close()


def test_short_run_on_cartpole_trains_and_its_checkpoint_round_trips(tmp_path):
    config = _config(env="CartPole-v1", num_envs=4, num_steps=128, minibatch=128, epochs=4, ent_coef=0.01,
                     learning_rate=1e-3)
    learner = DDESLearner(config, seed=0)
    before = learner.evaluate(episodes=5).fitness
    for iteration in range(8):
        _, stats = learner.train_iteration()
        assert all(np.isfinite(v) for v in stats.values()) or iteration == 0  # the first has no prior
    after = learner.evaluate(episodes=5).fitness
    assert after > 50 and after > 3 * before, (before, after)
    assert learner.scaling.alpha != 0.1 and len(learner.buffer) == 5
    save_checkpoint(learner_state(learner), tmp_path / "last.safetensors")
    resumed = DDESLearner(config, seed=7)
    load_learner_state(resumed, load_checkpoint(tmp_path / "last.safetensors"))
    assert resumed.iteration == learner.iteration and len(resumed.buffer) == 0  # the buffer refills
    # the same rollout, with the buffer dropped on both sides, gives the same update to the bit
    learner.state_replaced()
    rollout = learner.collect_rollout()
    stats_a, stats_b = learner.update(rollout), resumed.update(rollout)
    assert [stats_a[k] for k in DIAGNOSTICS] == [stats_b[k] for k in DIAGNOSTICS]
    for a, b in zip(_params(learner), _params(resumed), strict=True):
        assert torch.equal(a, b)
    learner.close()
    resumed.close()


def test_smoke_run_fills_its_archive(tmp_path):
    summary = pdo.run(SMOKE, mode="serial", run_dir=tmp_path)
    assert summary.method == "ddes" and summary.learner_env_steps == [1024, 1024]
    assert summary.exploitations == 0 and summary.diversity_phases == 0
    archive = pdo.load_run(tmp_path).archive
    assert len(archive) == 4  # 2 learners x 9 evaluations compete for 4 places
