"""One auxiliary (diversity) phase of PDO, pure: agents and states in, diversified agents out.

The paper: "elect the best M agents from the archive, improve their population diversity via
determinants". Each agent sees the sampled states through its own observation statistics;
a fresh Adam (``diversity.learning_rate``) runs ``diversity.epochs`` steps maximising
``det(beta K + (1 - beta) I)`` (``diversity.objective``; the paper's J_D and the public code's
objective) of the configured kernel, each step on a fresh draw of ``states_per_batch`` states
(with replacement, as the public code draws); a bounded log std is projected back to
``max_log_std`` after each step (pdo/agent/nets.py). Only the policy networks move: an agent here is
its ``policy.*`` and ``obs_norm.*`` tensors, all the phase reads or changes.

The log-determinant before and after the phase is measured on one draw of states, the same for
both, so the gain is not mixed with the noise of two different samples.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
import torch

from pdo.agent.layout import POLICY, key
from pdo.agent.nets import population_outputs, project_log_std_after_steps
from pdo.agent.normalization import ObservationNormalizer
from pdo.agent.policy import policy_from_state
from pdo.algorithms.diversity import mean_pairwise_distance, population_kernel, surrogate_logdet
from pdo.config import RunConfig


@dataclass
class PhaseResult:
    states: list[dict[str, np.ndarray]]  # the agents' states as given, with diversified policy weights
    policies: list  # the diversified policy networks
    normalizers: list[ObservationNormalizer]
    logdets: list[float]  # on each training step's own draw of states, before its update
    logdet_before: float  # on the yardstick draw, before the first step (copies already separated)
    logdet_after: float  # on the same draw, after the last step
    # issue 25's diagnostic: the objective's gradient norm over every policy weight at each step, and the
    # mean pairwise distance of the agents' action means (or probabilities) on the yardstick draw
    grad_norms: list[float] = field(default_factory=list)
    distance_before: float = float("nan")
    distance_after: float = float("nan")


#: relative size of the perturbation that separates exact copies (see _break_ties)
COPY_JITTER = 0.05


def _break_ties(policies: list, rng: np.random.Generator) -> None:
    """Perturb a policy whose weights exactly equal an earlier one's.

    The surrogate determinant stays finite for copies (the paper's point), but its gradient is
    exactly zero there: the RBF of a zero distance is flat. So a copy (PBT exploitation, or an
    archive with fewer elites than M) gets Gaussian noise of ``COPY_JITTER`` times each tensor's
    spread before the phase, and the determinant then pushes the two apart.
    """
    seen: list[list[torch.Tensor]] = []
    for policy in policies:
        params = list(policy.parameters())
        if any(all(torch.equal(a, b) for a, b in zip(params, other, strict=True)) for other in seen):
            with torch.no_grad():
                for p in params:
                    scale = COPY_JITTER * (float(p.std()) if p.numel() > 1 else 0.0) + 1e-3
                    p.add_(torch.as_tensor(rng.normal(0.0, scale, size=tuple(p.shape)), dtype=p.dtype))
            if hasattr(policy, "project_log_std_"):  # the jitter keeps max_log_std too
                policy.project_log_std_()
        seen.append([p.detach().clone() for p in params])


def _kernel(config: RunConfig, outputs, discrete: bool) -> torch.Tensor:
    if discrete:
        return population_kernel("jsd", probs=outputs)
    means, stds = outputs
    div = config.diversity
    return population_kernel("w2", means=means, stds=stds, include_std=div.include_std,
                             normalization=div.normalization)


def _outputs(policies: list, normalizers: list, batch: np.ndarray):
    obs = torch.as_tensor(np.stack([n(batch) for n in normalizers]))  # (M, S, obs_dim), each agent's own view
    return population_outputs(policies, obs)


def _logdet(config: RunConfig, outputs, discrete: bool) -> torch.Tensor:
    return surrogate_logdet(_kernel(config, outputs, discrete), config.diversity.beta)


def _measure(config: RunConfig, policies: list, normalizers: list, batch: np.ndarray, discrete: bool):
    """log det and the mean pairwise action distance on ``batch``, without a graph."""
    with torch.no_grad():
        outputs = _outputs(policies, normalizers, batch)
        actions = outputs if discrete else outputs[0]
        return float(_logdet(config, outputs, discrete)), float(mean_pairwise_distance(actions))


def diversify(config: RunConfig, agents: list[dict[str, np.ndarray]], states: np.ndarray,
              obs_space: gym.Space, action_space: gym.Space, rng: np.random.Generator) -> PhaseResult:
    """``agents``: learner-state tensor dicts (M >= 2); ``states``: raw observations ``(N, obs_dim)``."""
    if len(agents) < 2:
        raise ValueError("a diversity phase needs at least two agents")
    discrete = isinstance(action_space, gym.spaces.Discrete)
    if discrete != (config.diversity.kernel == "jsd"):
        kind = type(action_space).__name__
        raise ValueError(f"kernel {config.diversity.kernel!r} does not fit a {kind} action space")
    built = [policy_from_state(config, agent, obs_space, action_space) for agent in agents]
    policies, normalizers = [p for p, _ in built], [n for _, n in built]
    _break_ties(policies, rng)
    parameters = [p for policy in policies for p in policy.parameters()]
    optimizer = torch.optim.Adam(parameters, lr=config.diversity.learning_rate)
    project_log_std_after_steps(optimizer, *policies)  # max_log_std holds after each step (pdo/agent/nets.py)
    div = config.diversity

    def draw() -> np.ndarray:
        return states[rng.choice(len(states), size=div.states_per_batch, replace=True)]

    yardstick = draw()
    before, distance_before = _measure(config, policies, normalizers, yardstick, discrete)
    logdets, grad_norms = [], []
    for _ in range(div.epochs):
        logdet = _logdet(config, _outputs(policies, normalizers, draw()), discrete)
        logdets.append(float(logdet.detach()))
        objective = logdet.exp() if div.objective == "det" else logdet
        optimizer.zero_grad(set_to_none=True)
        (-objective).backward()
        grad_norms.append(float(torch.sqrt(sum(p.grad.square().sum() for p in parameters if p.grad is not None))))
        optimizer.step()
    after, distance_after = _measure(config, policies, normalizers, yardstick, discrete)
    new_states = []
    for agent, policy in zip(agents, policies, strict=True):
        updated = dict(agent)
        for name, tensor in policy.state_dict().items():
            updated[key(POLICY, name)] = tensor.detach().numpy().copy()
        new_states.append(updated)
    return PhaseResult(new_states, policies, normalizers, logdets, before, after, grad_norms, distance_before,
                       distance_after)
