"""The run's agent schema: every tensor name, shape and dtype a learner state of this run may hold.

Built from the run's config and its spaces by computing the shapes the learner's networks
(:mod:`pdo.agent.nets`) and statistics give, without torch: the archive and the coordinator do not load
it (about 2.5 s of CPU at each process start). ``tests/test_agent_schema.py`` checks the layout
against the real networks' ``state_dict`` and ``parameters()`` for every config under configs/.

The archive checks each submission against it, and its values for sense (:mod:`pdo.agent.sense`),
and refuses the rest with a reason; the diversifier and the learners check what they load, so an
agent of another run, or a forged one, is skipped instead of crashing ``load_state_dict`` for the
rest of the run.

Layout (``learner/state.py``): exact names for ``policy.*``, ``value.*``, ``obs_norm.*``,
``reward_norm.*``, ``counters.*`` and ``rng.numpy``; optimiser slots ``<optim>.<i>.<key>`` for
each parameter ``i`` (Adam's ``exp_avg`` / ``exp_avg_sq`` of that parameter's shape and its
``step``), optional (Adam has none before its first step); ``<optim>.lr`` (one parameter group);
``rng.torch`` (bytes, optional: exploitation does not take it).
A diversified agent's submission (``part="policy"``) holds exactly the ``policy.*`` and
``obs_norm.*`` tensors.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from pdo.config import RunConfig

from .layout import COUNTERS, OBS_NORM, POLICY, REWARD_NORM, RNG_NUMPY, RNG_TORCH, VALUE, is_policy_part, key
from .sense import check_values

ADAM_SLOTS = ("exp_avg", "exp_avg_sq", "step")
RNG_TORCH_MAX = 1 << 16  # bytes of torch's CPU generator state (5056 today)


@dataclass(frozen=True)
class AgentSchema:
    exact: dict[str, tuple[tuple[int, ...], str]]  # name -> (shape, dtype)
    parameters: tuple[tuple[int, ...], ...]  # the optimisers' parameter shapes, by index
    optimizers: tuple[str, ...]  # optim (and aux_optim for PPG)

    @classmethod
    def build(cls, config: RunConfig, obs_space: gym.Space, action_space: gym.Space) -> AgentSchema:
        ppo = config.learner.ppo
        obs_dim = int(np.prod(obs_space.shape))
        policy = policy_layout(obs_dim, action_space, ppo.hidden_sizes, aux_value=config.learner.phasic,
                               state_std=ppo.state_std_range is not None)
        value = mlp_layout("net", obs_dim, ppo.hidden_sizes, 1)
        exact: dict[str, tuple[tuple[int, ...], str]] = {}
        for prefix, layout in ((POLICY, policy), (VALUE, value)):
            for name, shape in layout:
                exact[f"{prefix}.{name}"] = (shape, "float32")
        for prefix, shape in ((OBS_NORM, tuple(obs_space.shape)), (REWARD_NORM, ())):
            # RunningMeanStd.state_dict() of pdo/agent/normalization.py
            exact.update({f"{prefix}.mean": (shape, "float64"), f"{prefix}.var": (shape, "float64"),
                          f"{prefix}.count": ((), "float64")})
        exact[key(REWARD_NORM, "returns")] = ((config.env.num_envs,), "float64")
        exact[key(COUNTERS, "env_steps")] = exact[key(COUNTERS, "iteration")] = ((), "int64")
        exact[RNG_NUMPY] = ((37,), "uint8")
        parameters = tuple(shape for _, shape in [*policy, *value])
        optimizers = ("optim", "aux_optim") if config.learner.phasic else ("optim",)
        for optimizer in optimizers:  # one parameter group each
            exact[f"{optimizer}.lr"] = ((1,), "float64")
        return cls(exact, parameters, optimizers)

    def example(self, part: str = "full") -> dict[str, np.ndarray]:
        """A sane state of this layout, for tests and tools: zero weights (std 1), fresh normalisers
        (count 1e-4, variance 1, as pdo/agent/normalization.py starts), the optimisers before their first
        step at a learning rate of 3e-4. It passes :meth:`check_state`."""
        state = {name: np.zeros(shape, dtype) for name, (shape, dtype) in self.exact.items()
                 if part == "full" or is_policy_part(name)}
        for name in state:
            if name.endswith((".var", ".count")) and name.startswith((f"{OBS_NORM}.", f"{REWARD_NORM}.")):
                state[name] = np.full_like(state[name], 1.0 if name.endswith(".var") else 1e-4)
            elif name.endswith(".lr"):
                state[name] = np.full_like(state[name], 3e-4)
        if part == "full":
            state[RNG_TORCH] = np.zeros(16, np.uint8)
        return state

    @classmethod
    def for_run(cls, config: RunConfig) -> AgentSchema:
        env = gym.make(config.env.id, **config.env.kwargs)
        try:
            return cls.build(config, env.observation_space, env.action_space)
        finally:
            env.close()

    def check(self, shapes: Mapping[str, tuple[tuple[int, ...], str]], part: str = "full") -> None:
        """``shapes``: name -> (shape, dtype) of a state. ValueError naming the first misfit."""
        if part == "policy":
            wanted = {k: v for k, v in self.exact.items() if is_policy_part(k)}
            if set(shapes) != set(wanted):
                raise ValueError(_names_differ(set(shapes), set(wanted)))
        elif part == "full":
            missing = set(self.exact) - set(shapes)
            if missing:
                raise ValueError(f"the agent lacks {sorted(missing)[:5]} (this run's agents hold them)")
            wanted = self.exact
        else:
            raise ValueError(f"part must be 'full' or 'policy', got {part!r}")
        for name, (shape, dtype) in shapes.items():
            expected = wanted.get(name) or (self._optional(name) if part == "full" else None)
            if expected is None:
                raise ValueError(f"tensor {name!r} is not part of this run's agents")
            want_shape, want_dtype = expected
            if dtype != want_dtype or (want_shape is not None and tuple(shape) != want_shape):
                raise ValueError(f"tensor {name!r} is {dtype} {list(shape)}; this run's agents hold "
                                 f"{want_dtype} {list(want_shape) if want_shape is not None else '(any length)'}")

    def _optional(self, name: str) -> tuple[tuple[int, ...] | None, str] | None:
        """Optimiser slots, learning rates and the torch generator: their shape from the name."""
        if name == RNG_TORCH:
            return None, "uint8"  # its length is checked by check_state
        optimizer, _, rest = name.partition(".")
        if optimizer not in self.optimizers:
            return None
        index, _, slot = rest.partition(".")
        if not index.isdigit() or int(index) >= len(self.parameters) or slot not in ADAM_SLOTS:
            return None
        return ((), "float32") if slot == "step" else (self.parameters[int(index)], "float32")

    def held(self, state: Mapping[str, Any]) -> dict[str, Any]:
        """The tensors of ``state`` that this run's full layout holds, with its shapes and dtypes
        (``rng.torch`` within its bound): all that a diversified child may inherit from its parent,
        whatever an older build let that parent carry."""
        kept = {}
        for name, value in state.items():
            expected = self.exact.get(name) or self._optional(name)
            if expected is None or str(value.dtype) != expected[1]:
                continue
            shape = tuple(value.shape)
            if (expected[0] is not None and shape != expected[0]) or (
                    name == RNG_TORCH and (len(shape) != 1 or shape[0] > RNG_TORCH_MAX)):
                continue
            kept[name] = value
        return kept

    def check_state(self, state: Mapping[str, Any], part: str = "full") -> None:
        """The same check on a ``{name: ndarray or WireTensor}`` state, then its values' sense
        (:func:`pdo.agent.sense.check_values`: finite weights within a bound, counts > 0, ...)."""
        shapes = {name: (tuple(value.shape), str(value.dtype)) for name, value in state.items()}
        self.check(shapes, part)
        torch_rng = shapes.get(RNG_TORCH)
        if torch_rng is not None and (len(torch_rng[0]) != 1 or torch_rng[0][0] > RNG_TORCH_MAX):
            raise ValueError(f"tensor 'rng.torch' must be at most {RNG_TORCH_MAX} bytes")
        check_values(state)


def _names_differ(given: set[str], wanted: set[str]) -> str:
    extra, missing = sorted(given - wanted)[:5], sorted(wanted - given)[:5]
    return f"the agent's tensors do not match this run's: unexpected {extra}, missing {missing}"


Layout = list[tuple[str, tuple[int, ...]]]  # (state_dict name, shape), in parameters() order


def mlp_layout(prefix: str, in_dim: int, hidden_sizes, out_dim: int) -> Layout:
    """:func:`pdo.agent.nets.mlp`: an ``nn.Sequential`` whose Linear layers sit at the even indices."""
    layout, width = [], in_dim
    for index, units in enumerate([*hidden_sizes, out_dim]):
        layout += [(f"{prefix}.{2 * index}.weight", (units, width)), (f"{prefix}.{2 * index}.bias", (units,))]
        width = units
    return layout


def policy_layout(obs_dim: int, action_space: gym.Space, hidden_sizes, aux_value: bool,
                  state_std: bool = False) -> Layout:
    """:class:`pdo.agent.nets.GaussianPolicy` / :class:`pdo.agent.nets.CategoricalPolicy`: a module's own
    parameters (the log std) come before its children's, in both ``state_dict`` and ``parameters()``,
    the children in the order the constructor makes them (trunk, mean head, aux head, std head)."""
    hidden_sizes = list(hidden_sizes)
    trunk = mlp_layout("trunk", obs_dim, hidden_sizes[:-1], hidden_sizes[-1])
    features = hidden_sizes[-1]
    if isinstance(action_space, gym.spaces.Discrete):
        own, head, outputs = [], "logits_head", int(action_space.n)
    else:
        outputs = int(np.prod(action_space.shape))
        own, head = [("log_std", (outputs,))], "mean_head"
    layout = [*own, *trunk, (f"{head}.weight", (outputs, features)), (f"{head}.bias", (outputs,))]
    if aux_value:
        layout += [("aux_head.weight", (1, features)), ("aux_head.bias", (1,))]
    if state_std and not isinstance(action_space, gym.spaces.Discrete):
        layout += [("std_head.weight", (outputs, features)), ("std_head.bias", (outputs,))]
    return layout
