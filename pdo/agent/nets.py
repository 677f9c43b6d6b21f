"""Policy and value networks shared by the learners and the diversifier.

MLPs with orthogonal initialisation (gain sqrt(2) on hidden layers, 0.01 on the policy head,
1 on value heads), as in the PPO reference implementation and CleanRL. Gaussian policies have a
state-independent log-std parameter. Shapes: ``obs`` is ``(..., obs_dim)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn
from torch.distributions import Categorical, Independent, Normal

ACTIVATIONS: dict[str, type[nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU}
_LOG_2PI = math.log(2.0 * math.pi)
_LOG_2PI_E = math.log(2.0 * math.pi * math.e)


def _init(layer: nn.Linear, gain: float) -> nn.Linear:
    nn.init.orthogonal_(layer.weight, gain)
    nn.init.zeros_(layer.bias)
    return layer


def mlp(
    in_dim: int, hidden_sizes: Sequence[int], out_dim: int, activation: str = "tanh", out_gain: float = 1.0
) -> nn.Sequential:
    """Linear-activation stack ending in a linear layer of ``out_dim`` units."""
    if activation not in ACTIVATIONS:
        raise ValueError(f"unknown activation {activation!r}; expected one of {sorted(ACTIVATIONS)}")
    layers: list[nn.Module] = []
    width = in_dim
    for hidden in hidden_sizes:
        layers += [_init(nn.Linear(width, hidden), math.sqrt(2.0)), ACTIVATIONS[activation]()]
        width = hidden
    layers.append(_init(nn.Linear(width, out_dim), out_gain))
    return nn.Sequential(*layers)


class GaussianPolicy(nn.Module):
    """Diagonal Gaussian policy: MLP mean, state-independent log std.

    ``aux_value`` adds PPG's auxiliary value head on the policy trunk's output features.

    ``max_log_std`` (None: unbounded) bounds the log std from above by projection, not in the
    forward pass: the forward pass always uses the raw ``log_std`` parameter, and
    :meth:`project_log_std_` clamps the parameter in place after every optimiser step that can
    move it (:func:`project_log_std_after_steps` registers that on an optimiser), after a loaded
    state and at construction. A clamp inside the forward pass passes no gradient once the
    parameter is above the bound, and an upward step from just below the bound lands it there
    (saved runs hold 0.001-0.002 against 0); then neither the entropy bonus nor the policy gradient could
    ever lower it again: the noise froze at the bound. With the projection the gradient always
    reaches the parameter, a step that pushes it down moves it below the bound at once, and a
    step that pushes it up ends at the bound.

    ``state_std_range`` c (None: off): the log std of a state is ``log_std + c * tanh(std_head(f))``,
    ``f`` the trunk's features and ``std_head`` a linear layer that starts at zero, so a new policy's
    noise is the state-independent one; ``tanh`` keeps each state within c of the shared part and
    passes gradient everywhere (no clamp).
    """

    discrete = False

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        hidden_sizes: Sequence[int] = (64, 64),
        activation: str = "tanh",
        init_log_std: float = 0.0,
        aux_value: bool = False,
        max_log_std: float | None = None,
        state_std_range: float | None = None,
    ) -> None:
        super().__init__()
        self.max_log_std, self.state_std_range = max_log_std, state_std_range
        self.trunk = mlp(obs_dim, hidden_sizes[:-1], hidden_sizes[-1], activation, math.sqrt(2.0))
        self.trunk.append(ACTIVATIONS[activation]())
        self.mean_head = _init(nn.Linear(hidden_sizes[-1], action_dim), 0.01)
        self.log_std = nn.Parameter(torch.full((action_dim,), float(init_log_std)))
        self.aux_head = _init(nn.Linear(hidden_sizes[-1], 1), 1.0) if aux_value else None
        self.std_head = None
        if state_std_range is not None:  # zero weights: every state starts at the shared log std
            self.std_head = nn.Linear(hidden_sizes[-1], action_dim)
            nn.init.zeros_(self.std_head.weight)
            nn.init.zeros_(self.std_head.bias)
        self.project_log_std_()  # an init_log_std above the bound starts at the bound

    @torch.no_grad()
    def project_log_std_(self) -> None:
        """Clamp the ``log_std`` parameter in place to at most ``max_log_std`` (a no-op when unbounded)."""
        if self.max_log_std is not None:
            self.log_std.clamp_(max=self.max_log_std)

    def _heads(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Means ``(..., action_dim)`` and log stds (``(action_dim,)``, or per state like the means)."""
        features = self.trunk(obs)
        mean = self.mean_head(features)
        if self.std_head is None:
            return mean, self.log_std
        return mean, self.log_std + self.state_std_range * torch.tanh(self.std_head(features))

    def log_std_at(self, obs: torch.Tensor) -> torch.Tensor:
        """The log std at each of ``obs``, ``(..., action_dim)``."""
        mean, log_std = self._heads(obs)
        return log_std.expand_as(mean)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(..., obs_dim)`` -> means and stds, each ``(..., action_dim)``."""
        mean, log_std = self._heads(obs)
        return mean, log_std.exp().expand_as(mean)

    def distribution(self, obs: torch.Tensor) -> Independent:
        mean, std = self(obs)
        return Independent(Normal(mean, std), 1)

    def sample(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Actions and their log-probabilities (closed form: no distribution objects)."""
        mean, log_std = self._heads(obs)
        action = mean + log_std.exp() * torch.randn_like(mean)
        return action, self._log_prob(mean, log_std, action)

    def evaluate_actions(self, obs: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Log-probabilities of ``actions`` and the entropy, both ``(...)``."""
        mean, log_std = self._heads(obs)
        entropy = (0.5 * _LOG_2PI_E + log_std).sum(-1).expand(mean.shape[:-1])
        return self._log_prob(mean, log_std, actions), entropy

    @staticmethod
    def _log_prob(mean: torch.Tensor, log_std: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        z = (actions - mean) * torch.exp(-log_std)
        return -0.5 * z.square().sum(-1) - log_std.sum(-1) - 0.5 * mean.shape[-1] * _LOG_2PI

    def deterministic_action(self, obs: torch.Tensor) -> torch.Tensor:
        return self(obs)[0]

    def aux_value(self, obs: torch.Tensor) -> torch.Tensor:
        if self.aux_head is None:
            raise RuntimeError("this policy was built without an auxiliary value head")
        return self.aux_head(self.trunk(obs)).squeeze(-1)


class CategoricalPolicy(nn.Module):
    """Softmax policy over ``num_actions`` discrete actions."""

    discrete = True

    def __init__(
        self,
        obs_dim: int,
        num_actions: int,
        hidden_sizes: Sequence[int] = (64, 64),
        activation: str = "tanh",
        aux_value: bool = False,
    ) -> None:
        super().__init__()
        self.trunk = mlp(obs_dim, hidden_sizes[:-1], hidden_sizes[-1], activation, math.sqrt(2.0))
        self.trunk.append(ACTIVATIONS[activation]())
        self.logits_head = _init(nn.Linear(hidden_sizes[-1], num_actions), 0.01)
        self.aux_head = _init(nn.Linear(hidden_sizes[-1], 1), 1.0) if aux_value else None

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """``(..., obs_dim)`` -> action probabilities ``(..., num_actions)``."""
        return torch.softmax(self.logits_head(self.trunk(obs)), dim=-1)

    def distribution(self, obs: torch.Tensor) -> Categorical:
        return Categorical(logits=self.logits_head(self.trunk(obs)))

    def sample(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        log_probs = torch.log_softmax(self.logits_head(self.trunk(obs)), dim=-1)
        action = torch.multinomial(log_probs.exp().reshape(-1, log_probs.shape[-1]), 1)
        action = action.reshape(log_probs.shape[:-1])
        return action, log_probs.gather(-1, action.unsqueeze(-1)).squeeze(-1)

    def evaluate_actions(self, obs: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        log_probs = torch.log_softmax(self.logits_head(self.trunk(obs)), dim=-1)
        entropy = -(log_probs.exp() * log_probs).sum(-1)
        return log_probs.gather(-1, actions.long().unsqueeze(-1)).squeeze(-1), entropy

    def deterministic_action(self, obs: torch.Tensor) -> torch.Tensor:
        return self(obs).argmax(-1)

    def aux_value(self, obs: torch.Tensor) -> torch.Tensor:
        if self.aux_head is None:
            raise RuntimeError("this policy was built without an auxiliary value head")
        return self.aux_head(self.trunk(obs)).squeeze(-1)


class ValueNet(nn.Module):
    """State-value critic ``(..., obs_dim) -> (...)``."""

    def __init__(
        self, obs_dim: int, hidden_sizes: Sequence[int] = (64, 64), activation: str = "tanh"
    ) -> None:
        super().__init__()
        self.net = mlp(obs_dim, hidden_sizes, 1, activation, 1.0)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs).squeeze(-1)


Policy = GaussianPolicy | CategoricalPolicy


def project_log_std_after_steps(optimizer: torch.optim.Optimizer, *modules: nn.Module):
    """Register :meth:`GaussianPolicy.project_log_std_` on ``optimizer``: after each of its steps, every
    bounded Gaussian policy in ``modules`` (or inside them) whose ``log_std`` the optimiser holds
    is projected back to its bound. Returns the hook's handle, or None where no such policy is
    (categorical or unbounded policies, an optimiser without their log std).

    Use it at every optimiser that holds policy parameters; the hook is not part of the
    optimiser's state dict, so it survives ``load_state_dict``.
    """
    held = {id(p) for group in optimizer.param_groups for p in group["params"]}
    bounded = [m for module in modules for m in module.modules()
               if isinstance(m, GaussianPolicy) and m.max_log_std is not None and id(m.log_std) in held]
    if not bounded:
        return None

    def project(_optimizer, _args, _kwargs) -> None:
        for policy in bounded:
            policy.project_log_std_()

    return optimizer.register_step_post_hook(project)


def population_outputs(
    policies: Sequence[Policy], obs: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor] | torch.Tensor:
    """Differentiable action-distribution parameters of M policies on the same states.

    ``obs``: ``(S, obs_dim)`` shared, or ``(M, S, obs_dim)`` when each policy sees the states
    through its own observation normaliser. Returns ``(means, stds)`` of shape ``(M, S, A)`` for
    Gaussian policies, or probabilities ``(M, S, A)`` for categorical ones.
    """
    if not policies:
        raise ValueError("need at least one policy")
    kinds = {p.discrete for p in policies}
    if len(kinds) != 1:
        raise ValueError("a population must be all Gaussian or all categorical")
    if obs.dim() == 3 and obs.shape[0] != len(policies):
        raise ValueError(f"obs has {obs.shape[0]} per-policy batches for {len(policies)} policies")
    per_policy = [obs[i] if obs.dim() == 3 else obs for i in range(len(policies))]
    outputs = [p(o) for p, o in zip(policies, per_policy, strict=True)]
    if kinds == {True}:
        return torch.stack(outputs)
    means, stds = zip(*outputs, strict=True)
    return torch.stack(means), torch.stack(stds)
