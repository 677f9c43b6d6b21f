"""The names inside a saved agent: which tensor belongs to which part. One owner for the learner's
snapshot (learner/state.py), the run's schema (pdo/agent/schema.py), the wire's ``parts="policy"``
(pdo/wire/protocol.py), the archive's policy-only replies, the diversity phase and ``pdo evaluate``.

A name is ``<section>.<name inside it>``: ``policy.*`` and ``value.*`` (the networks' state_dict),
``obs_norm.*`` and ``reward_norm.*`` (running statistics), ``counters.*``, ``rng.numpy`` and
``rng.torch``, and per optimiser ``<optim>.<i>.<slot>`` and ``<optim>.lr``. The **policy part** is
what acting needs: the policy network and the observation statistics.

Pure: no torch, numpy only for the type of a state.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TypeVar

POLICY = "policy"
VALUE = "value"
OBS_NORM = "obs_norm"
REWARD_NORM = "reward_norm"
COUNTERS = "counters"
RNG_NUMPY = "rng.numpy"
RNG_TORCH = "rng.torch"
#: the sections of the policy part: what the diversity phase reads and changes, what evaluation loads
POLICY_SECTIONS = (POLICY, OBS_NORM)
POLICY_PREFIXES = tuple(f"{s}." for s in POLICY_SECTIONS)
#: the running statistics' tensors (pdo/agent/normalization.py's RunningMeanStd.state_dict())
STATISTICS = ("mean", "var", "count")
#: the policy's state-independent log std (a Gaussian policy's; absent for a discrete one)
LOG_STD = "policy.log_std"

V = TypeVar("V")


def key(section: str, name: str) -> str:
    """The saved name of ``name`` in ``section``: ``key("policy", "mean.weight")`` -> ``policy.mean.weight``."""
    return f"{section}.{name}"


def is_policy_part(name: str) -> bool:
    return name.startswith(POLICY_PREFIXES)


def policy_part(state: Mapping[str, V]) -> dict[str, V]:
    """The tensors of ``state`` that the policy part holds."""
    return {k: v for k, v in state.items() if is_policy_part(k)}


def section(state: Mapping[str, V], name: str) -> dict[str, V]:
    """The tensors of one section, by their names inside it: ``section(state, "policy")`` is the
    policy network's state_dict."""
    prefix = f"{name}."
    return {k[len(prefix):]: v for k, v in state.items() if k.startswith(prefix)}
