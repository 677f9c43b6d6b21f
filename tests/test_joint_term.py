"""A DvD minibatch step across the lockstep (two learners, the hub thread, the in-process bus)
equals autograd of the whole joint objective in one process."""

import math
import threading
from pathlib import Path

import numpy as np
import pytest
import torch

from pdo.algorithms.diversity import population_kernel, surrogate_det
from pdo.api import resolve_config
from pdo.coordinator.lockstep_hub import HubThread
from pdo.learner.joint_term import JointTerm
from pdo.learner.ppo import PPOLearner
from pdo.wire.bus import LocalBus
from pdo.wire.keys import RunKeys
from pdo.wire.wiring import connect

ROOT = Path(__file__).resolve().parents[1]
WEIGHT = 0.5


def _loss(learner: PPOLearner, obs: torch.Tensor) -> torch.Tensor:
    """Any differentiable function of both networks stands in for the PPO loss."""
    mean, _ = learner.policy(obs)
    return mean.sum(-1).mean() + learner.value(obs).mean()  # linear: an actor gradient of the order of the joint term's


def test_the_lockstep_step_equals_autograd_of_the_joint_objective(tmp_path):
    config = resolve_config(ROOT / "configs" / "smoke" / "dvd-pendulum.yaml", ["lockstep.sample_size=16"])
    bus = LocalBus()
    hub = HubThread(config, bus, tmp_path).start()
    hub.hub.weight = WEIGHT
    learners = [PPOLearner(config, seed) for seed in (11, 12)]
    batches = []
    for index, learner in enumerate(learners):
        rollout = learner.collect_rollout()  # real observations, and normalisers that differ
        raw, obs = rollout.raw_obs.reshape(-1, rollout.raw_obs.shape[-1])[:32], rollout.obs.flatten(0, 1)[:32]
        ports = connect(bus, "lockstep_member", RunKeys(config.run_id), index)
        learner.joint_term = JointTerm(ports, index, "w2", timeout_s=20.0)
        batches.append((raw, obs))
    before = [[p.detach().clone() for p in learner._parameters] for learner in learners]

    # the expected gradients: one process, one autograd over both learners
    pool = np.concatenate([raw for raw, _ in batches])
    states = pool[np.random.default_rng(config.seed_for("lockstep")).integers(len(pool), size=16)]
    means, stds = [], []
    for learner in learners:
        mean, std = learner.policy(torch.as_tensor(learner.obs_normalizer(states.astype(np.float32))))
        means.append(mean.double())
        stds.append(std.expand_as(mean).double())
    div = config.diversity
    kernel = population_kernel("w2", means=torch.stack(means), stds=torch.stack(stds), include_std=div.include_std,
                               normalization=div.normalization)
    joint = sum((1 - WEIGHT) * _loss(learner, obs) for learner, (_, obs) in zip(learners, batches, strict=True))
    joint = joint - WEIGHT * surrogate_det(kernel, div.beta)
    joint.backward()
    expected = [[torch.zeros_like(p) if p.grad is None else p.grad.detach().clone() for p in learner._parameters]
                for learner in learners]
    assert any(float(g.abs().sum()) > 0 for g in expected[0][:2])  # the policy's layers get the joint term
    # issue 25's diagnostic: the PPO term's actor gradient alone, (1 - lambda) scaled
    ppo_only = []
    for learner, (_, obs) in zip(learners, batches, strict=True):
        actor = list(learner.policy.parameters())
        grads = torch.autograd.grad((1 - WEIGHT) * _loss(learner, obs), actor, allow_unused=True)
        ppo_only.append([torch.zeros_like(p) if g is None else g for p, g in zip(actor, grads, strict=True)])

    # the distributed step: each learner in its own thread, SGD with lr 1 so that the change is the gradient
    errors = []

    def step(learner: PPOLearner, raw: np.ndarray, obs: torch.Tensor) -> None:
        try:
            optimizer = torch.optim.SGD(learner._parameters, lr=1.0)
            learner.joint_term.minibatch_step(_loss(learner, obs), raw, learner.policy, learner.obs_normalizer,
                                              optimizer, clip=lambda: None)
        except Exception as exc:  # reported below, on the test's thread
            errors.append(exc)

    threads = [threading.Thread(target=step, args=(learner, raw, obs))
               for learner, (raw, obs) in zip(learners, batches, strict=True)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(30)
    hub.close()
    assert not errors, errors
    for index, learner in enumerate(learners):
        assert learner.joint_term.counters.steps == 1 and learner.joint_term.counters.missed == 0
        actor = {id(p) for p in learner.policy.parameters()}
        joint_grads = [e for p, e in zip(learner._parameters, expected[index], strict=True) if id(p) in actor]
        reward, diversity = learner.joint_term._last_norms
        assert reward == pytest.approx(math.sqrt(sum(float(g.square().sum()) for g in ppo_only[index])), rel=1e-5)
        assert diversity == pytest.approx(math.sqrt(sum(float((e - g).square().sum()) for e, g in zip(
            joint_grads, ppo_only[index], strict=True))), rel=1e-3)
        norms = learner.joint_term.counters.take_norms()
        assert norms["joint_grad_ratio"] == pytest.approx(diversity / reward)
        for old, new, grad in zip(before[index], learner._parameters, expected[index], strict=True):
            np.testing.assert_allclose((old - new.detach()).numpy(), grad.numpy(), rtol=2e-4, atol=1e-6)
    rows = (tmp_path / "lockstep.csv").read_text().splitlines()
    assert len(rows) == 2 and rows[1].split(",")[2:5] == ["0 1", "0 1", str(WEIGHT)]
    record = dict(zip(rows[0].split(","), rows[1].split(","), strict=True))
    assert float(record["logdet"]) == pytest.approx(math.log(float(record["det"])), rel=1e-4)
    assert float(record["action_distance"]) > 0 and record["reward_grad_norm"] == ""  # norms come with the next step


def test_a_learner_with_no_hub_steps_alone_on_its_share_and_counts_a_miss():
    config = resolve_config(ROOT / "configs" / "smoke" / "dvd-pendulum.yaml")
    learner = PPOLearner(config, 3)
    rollout = learner.collect_rollout()
    raw, obs = rollout.raw_obs.reshape(-1, rollout.raw_obs.shape[-1])[:8], rollout.obs.flatten(0, 1)[:8]
    term = JointTerm(connect(LocalBus(), "lockstep_member", RunKeys(config.run_id), 0), 0, "w2", timeout_s=0.2)
    term.weight = 0.25  # the last lambda it knew
    optimizer = torch.optim.SGD(learner._parameters, lr=1.0)
    before = [p.detach().clone() for p in learner._parameters]
    loss = _loss(learner, obs)
    grads = [torch.zeros_like(p) if g is None else g for p, g in zip(learner._parameters, torch.autograd.grad(
        0.75 * loss, learner._parameters, retain_graph=True, allow_unused=True), strict=True)]
    term.minibatch_step(loss, raw, learner.policy, learner.obs_normalizer, optimizer, clip=lambda: None)
    assert (term.counters.steps, term.counters.missed) == (1, 1)
    assert term.counters.wait_s == pytest.approx(0.2, abs=0.15)
    for old, new, grad in zip(before, learner._parameters, grads, strict=True):
        np.testing.assert_allclose((old - new.detach()).numpy(), grad.numpy(), rtol=1e-5, atol=1e-7)
