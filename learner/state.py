"""The full learner state PBT exploitation copies, as a flat ``{name: ndarray}`` tensor dict.

Names: ``policy.*`` and ``value.*`` (network weights), ``<optimiser>.<param index>.<key>``
(Adam moments and step counts) and ``<optimiser>.lr`` for each of ``learner.optimizers()``
(``optim``; PPG adds ``aux_optim``), ``obs_norm.*`` and ``reward_norm.*`` (running
statistics, the running return included), ``counters.env_steps`` / ``counters.iteration``, and
``rng.numpy`` / ``rng.torch`` (uint8 bytes). The dict goes over the wire as
:func:`pdo.wire.protocol.tensor_dict` (msgpack) and to disk with :func:`save_checkpoint` (a safetensors
file with the run's config in its metadata, :mod:`pdo.agent.safetensors_io`); neither pickles.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from pdo.agent.layout import COUNTERS, OBS_NORM, POLICY, REWARD_NORM, RNG_NUMPY, RNG_TORCH, VALUE, key, section
from pdo.agent.safetensors_io import LEGACY_SUFFIX, SUFFIX, load_agent, save_agent

if TYPE_CHECKING:
    from pdo.config import RunConfig

    from .ppo import PPOLearner

_PCG_KEYS = ("state", "inc")


def _numpy_rng_bytes(rng: np.random.Generator) -> np.ndarray:
    state = rng.bit_generator.state
    if state["bit_generator"] != "PCG64":
        raise ValueError(f"only PCG64 generators are carried, got {state['bit_generator']}")
    words = [state["state"][k].to_bytes(16, "little") for k in _PCG_KEYS]
    extra = [state["has_uint32"].to_bytes(1, "little"), state["uinteger"].to_bytes(4, "little")]
    return np.frombuffer(b"".join(words + extra), np.uint8).copy()


def _restore_numpy_rng(rng: np.random.Generator, data: np.ndarray) -> None:
    raw = bytes(np.asarray(data, np.uint8))
    if len(raw) != 37:
        raise ValueError("rng.numpy must hold 37 bytes of PCG64 state")
    rng.bit_generator.state = {
        "bit_generator": "PCG64",
        "state": {k: int.from_bytes(raw[16 * i : 16 * (i + 1)], "little") for i, k in enumerate(_PCG_KEYS)},
        "has_uint32": raw[32],
        "uinteger": int.from_bytes(raw[33:37], "little"),
    }


def learner_state(learner: PPOLearner) -> dict[str, np.ndarray]:
    """Snapshot everything that defines the learner's future, as numpy arrays."""
    out: dict[str, np.ndarray] = {}
    for prefix, module in ((POLICY, learner.policy), (VALUE, learner.value)):
        for name, tensor in module.state_dict().items():
            out[key(prefix, name)] = tensor.detach().cpu().numpy().copy()
    for prefix, optimizer in learner.optimizers().items():
        optim = optimizer.state_dict()
        for index, slots in optim["state"].items():
            for slot, tensor in slots.items():
                out[f"{prefix}.{index}.{slot}"] = torch.as_tensor(tensor).detach().cpu().numpy().copy()
        out[f"{prefix}.lr"] = np.array([group["lr"] for group in optim["param_groups"]], np.float64)
    normalisers = ((OBS_NORM, learner.obs_normalizer.stats), (REWARD_NORM, learner.reward_scaler.stats))
    for prefix, stats in normalisers:
        for name, value in stats.state_dict().items():
            out[key(prefix, name)] = np.asarray(value, np.float64)
    out[key(REWARD_NORM, "returns")] = learner.reward_scaler.returns.copy()
    out[key(COUNTERS, "env_steps")] = np.array(learner.env_steps, np.int64)
    out[key(COUNTERS, "iteration")] = np.array(learner.iteration, np.int64)
    out[RNG_NUMPY] = _numpy_rng_bytes(learner.rng)
    out[RNG_TORCH] = torch.get_rng_state().numpy().copy()
    return out


def _flat_params(optim_state: dict) -> list[int]:
    return [i for group in optim_state["param_groups"] for i in group["params"]]


def load_learner_state(learner: PPOLearner, state: dict[str, np.ndarray], exploit: bool = False) -> None:
    """Copy a :func:`learner_state` snapshot into ``learner`` (``exploit=True``: PBT exploitation,
    which takes weights, optimiser and normaliser statistics but keeps the learner's own env-step
    counters and random streams; otherwise everything, as for a resume). Either way the learner's
    ``state_replaced()`` is called after the copy: PPG drops its auxiliary buffer, whose states
    and returns the replaced statistics normalised.

    Everything is validated against the learner's own shapes before anything changes, so a
    state from an incompatible network raises ValueError and leaves the learner untouched.
    """
    policy = {k: torch.as_tensor(v) for k, v in section(state, POLICY).items()}
    value = {k: torch.as_tensor(v) for k, v in section(state, VALUE).items()}
    for name, module, given in (("policy", learner.policy, policy), ("value", learner.value, value)):
        own = module.state_dict()
        if set(own) != set(given) or any(own[k].shape != given[k].shape for k in own):
            raise ValueError(f"the {name} tensors do not match this learner's network")
    obs_norm = section(state, OBS_NORM)
    if np.shape(obs_norm.get("mean")) != learner.obs_normalizer.stats.mean.shape:
        raise ValueError("the observation statistics do not match this learner's observations")
    optimizer_states = {}
    for prefix, optimizer in learner.optimizers().items():
        optim = optimizer.state_dict()
        slots: dict[int, dict[str, torch.Tensor]] = {}
        for name, tensor in section(state, prefix).items():
            if name != "lr":
                index, slot = name.split(".", 1)
                slots.setdefault(int(index), {})[slot] = torch.as_tensor(tensor).clone()
        if f"{prefix}.lr" not in state:
            raise ValueError(f"the state has no {prefix} optimiser")
        lrs = np.asarray(state[f"{prefix}.lr"], np.float64)
        if len(lrs) != len(optim["param_groups"]) or any(i >= len(_flat_params(optim)) for i in slots):
            raise ValueError(f"the {prefix} optimiser state does not match this learner's parameters")
        for group, lr in zip(optim["param_groups"], lrs, strict=True):
            group["lr"] = float(lr)
        optim["state"] = slots
        optimizer_states[prefix] = optim
    learner.policy.load_state_dict(policy)
    if hasattr(learner.policy, "project_log_std_"):  # an older state may sit above max_log_std (pdo/agent/nets.py)
        learner.policy.project_log_std_()
    learner.value.load_state_dict(value)
    for prefix, optimizer in learner.optimizers().items():
        optimizer.load_state_dict(optimizer_states[prefix])
    learner.obs_normalizer.stats.load_state_dict(obs_norm)
    reward = section(state, REWARD_NORM)
    learner.reward_scaler.stats.load_state_dict({k: reward[k] for k in ("mean", "var", "count")})
    learner.reward_scaler.returns = np.asarray(reward["returns"], np.float64).copy()
    learner.state_replaced()  # data kept across iterations (PPG's auxiliary buffer) belongs to the old state
    if exploit:
        return
    learner.env_steps = int(state[key(COUNTERS, "env_steps")])
    learner.iteration = int(state[key(COUNTERS, "iteration")])
    _restore_numpy_rng(learner.rng, state[RNG_NUMPY])
    torch.set_rng_state(torch.as_tensor(state[RNG_TORCH], dtype=torch.uint8))


def checkpoint_file(path: str | Path) -> Path | None:
    """The checkpoint at ``path`` (``NAME.safetensors``, as pdo/records/run_dir.py names it), else the older
    ``NAME.pdoc`` beside it (runs from before format 1), else None."""
    for candidate in (Path(path).with_suffix(SUFFIX), Path(path).with_suffix(LEGACY_SUFFIX)):
        if candidate.exists():
            return candidate
    return None


def save_checkpoint(state: dict[str, np.ndarray], path: str | Path, config: RunConfig | None = None,
                    info: Mapping[str, Any] | None = None) -> None:
    """Write a learner state atomically as ``*.safetensors``; ``config`` (embedded as YAML) and
    ``info`` (fitness, descriptor, ... of the evaluation it follows) make it self-contained."""
    save_agent(path, state, "checkpoint", config=config, info=info)


def load_checkpoint(path: str | Path) -> dict[str, np.ndarray]:
    """A learner state from a checkpoint or an exported elite (an older ``.pdoc`` too); ValueError
    (:class:`pdo.agent.safetensors_io.AgentFileError`) with the reason for anything else."""
    return load_agent(path).state
