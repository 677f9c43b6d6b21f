"""The distributed joint term equals autograd of the whole objective in one process."""

import math

import pytest
import torch

from pdo.agent.nets import CategoricalPolicy, GaussianPolicy
from pdo.algorithms.diversity import population_kernel, surrogate_det
from pdo.algorithms.joint_diversity import apply_output_gradient, joint_output_gradients

BETA, WEIGHT = 0.99, 0.5


def _population(kind: str, size: int) -> list:
    torch.manual_seed(size)
    if kind == "w2":
        policies = [GaussianPolicy(5, 3, [8], "tanh", init_log_std=-0.3) for _ in range(size)]
    else:
        policies = [CategoricalPolicy(5, 4, [8], "tanh") for _ in range(size)]
    for policy in policies:  # away from the near-identical initial outputs
        for parameter in policy.parameters():
            parameter.data.add_(0.3 * torch.randn_like(parameter))
    return policies


def _outputs(kind, policy, obs):
    if kind == "w2":
        means, stds = policy(obs)
        return {"means": means, "stds": stds}
    return {"probs": policy(obs)}


@pytest.mark.parametrize("kind", ["w2", "jsd"])
@pytest.mark.parametrize("size", [2, 3, 5])
def test_each_learners_share_equals_autograd_of_the_joint_objective(kind, size):
    policies = _population(kind, size)
    obs = torch.randn(size, 16, 5)  # each learner sees the states through its own normaliser
    # one process: autograd of -weight * det over every learner's parameters
    outputs = [_outputs(kind, p, obs[i]) for i, p in enumerate(policies)]
    stacked = {name: torch.stack([o[name] for o in outputs]) for name in outputs[0]}
    det = surrogate_det(population_kernel(kind, include_std=False, normalization="per_state", **stacked), BETA)
    expected = torch.autograd.grad(-WEIGHT * det, [q for p in policies for q in p.parameters()], allow_unused=True)
    # distributed: gather detached outputs, split the gradient, each learner backprops its slice
    fresh = [_outputs(kind, p, obs[i]) for i, p in enumerate(policies)]
    joint = joint_output_gradients(kind, [{k: v.detach() for k, v in o.items()} for o in fresh], BETA, WEIGHT,
                                   include_std=False, normalization="per_state")
    for policy, output, grads in zip(policies, fresh, joint.grads, strict=True):
        policy.zero_grad()
        apply_output_gradient(output, grads)
    got = [q.grad for p in policies for q in p.parameters()]
    assert joint.det == pytest.approx(float(det.detach()), rel=1e-6)
    assert joint.logdet == pytest.approx(math.log(float(det.detach())), rel=1e-6, abs=1e-9)
    first = stacked[next(iter(stacked))].detach()  # means (w2) or probs (jsd): the diagnostic's distance, by loop
    pairs = [(first[i] - first[j]).norm(dim=-1).mean() for i in range(size) for j in range(i + 1, size)]
    assert joint.action_distance == pytest.approx(float(torch.stack(pairs).mean()), rel=1e-5)
    assert joint.grad_norm == pytest.approx(math.sqrt(sum(float(g.square().sum()) for grads in joint.grads
                                                          for g in grads.values())), rel=1e-6)
    assert any(e is not None and e.abs().max() > 1e-6 for e in expected)  # the term does move the actors
    for e, g in zip(expected, got, strict=True):
        if e is None:
            assert g is None or torch.count_nonzero(g) == 0
        else:
            torch.testing.assert_close(g, e, rtol=1e-5, atol=1e-9)


def test_bad_outputs_are_refused():
    good = {"means": torch.zeros(4, 2), "stds": torch.ones(4, 2)}
    with pytest.raises(ValueError, match="at least two"):
        joint_output_gradients("w2", [good], BETA, WEIGHT)
    with pytest.raises(ValueError, match="expected outputs"):
        joint_output_gradients("w2", [good, {"probs": torch.ones(4, 2)}], BETA, WEIGHT)
    with pytest.raises(ValueError, match="one \\(states, actions\\) shape"):
        joint_output_gradients("w2", [good, {"means": torch.zeros(3, 2), "stds": torch.ones(3, 2)}], BETA, WEIGHT)
    with pytest.raises(ValueError, match="unknown kernel"):
        joint_output_gradients("rbf", [good, good], BETA, WEIGHT)
