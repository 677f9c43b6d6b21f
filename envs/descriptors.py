"""Behaviour descriptors: pluggable per-task functions from a recorded episode to a vector.

An evaluation averages the descriptor over its episodes; the MAP-Elites grid bins the result.
Register a new one with ``@register_descriptor("name")`` and name it in ``env.descriptor``, or
name a function of your own there as ``module:function`` (imported on first use): every
descriptor is resolved by :func:`get_descriptor`.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class EpisodeRecord:
    """One evaluation episode: the actions sent to the env ``(T, A)``, its last ``info``."""

    actions: np.ndarray
    final_info: dict[str, Any] = field(default_factory=dict)
    length: int = 0
    total_return: float = 0.0


Descriptor = Callable[[EpisodeRecord], np.ndarray]
_REGISTRY: dict[str, Descriptor] = {}


def register_descriptor(name: str) -> Callable[[Descriptor], Descriptor]:
    def decorate(fn: Descriptor) -> Descriptor:
        if name in _REGISTRY:
            raise ValueError(f"descriptor {name!r} is already registered")
        _REGISTRY[name] = fn
        return fn

    return decorate


def get_descriptor(name: str) -> Descriptor:
    """The descriptor ``env.descriptor`` names: a registered name, or ``module:function`` (imported).

    ValueError naming what failed: an unknown name, a module that does not import, a missing or
    non-callable attribute."""
    if ":" in name:
        return _import_descriptor(name)
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown descriptor {name!r}; known: {', '.join(sorted(_REGISTRY))} "
                         "(or module:function)") from None


def _import_descriptor(reference: str) -> Descriptor:
    module_name, _, attribute = reference.partition(":")
    if not module_name or not attribute or ":" in attribute:
        raise ValueError(f"descriptor {reference!r}: expected module:function, e.g. mypkg.descriptors:my_bd")
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:  # the user's module: any error of its import is the config's fault
        raise ValueError(f"descriptor {reference!r}: cannot import {module_name!r}: {exc}") from exc
    fn = getattr(module, attribute, None)
    if fn is None:
        raise ValueError(f"descriptor {reference!r}: module {module_name!r} has no {attribute!r}")
    if not callable(fn):
        raise ValueError(f"descriptor {reference!r}: {attribute!r} is a {type(fn).__name__}, not a function")
    return fn


def descriptor_names() -> list[str]:
    return sorted(_REGISTRY)


@register_descriptor("humanoid_com_x_length")
def humanoid_com_x_length(episode: EpisodeRecord) -> np.ndarray:
    """The authors' Humanoid descriptor: final centre-of-mass x / 16 and length / 1000, in [0, 1]."""
    if "x_position" not in episode.final_info:
        raise ValueError("humanoid_com_x_length needs info['x_position'] (Gymnasium's Humanoid reports it)")
    x = float(episode.final_info["x_position"])
    return np.clip(np.array([x / 16.0, episode.length / 1000.0]), 0.0, 1.0)


@register_descriptor("dogfight_elevator_roll")
def dogfight_elevator_roll(episode: EpisodeRecord) -> np.ndarray:
    """The paper's dogfight descriptor: mean elevator and mean roll commanded, each in [-1, 1].

    The env reports it in ``info["descriptor"]`` at episode end; without it, the recorded
    actions (index 1 elevator, index 2 roll) give the same numbers.
    """
    if "descriptor" in episode.final_info:
        return np.asarray(episode.final_info["descriptor"], np.float64)
    actions = np.clip(np.asarray(episode.actions, np.float64), -1.0, 1.0)
    return actions[:, 1:3].mean(0)


@register_descriptor("mean_action")
def mean_action(episode: EpisodeRecord) -> np.ndarray:
    """Mean action per dimension, clipped to [-1, 1]: a generic descriptor for any Box task."""
    return np.clip(np.asarray(episode.actions, np.float64), -1.0, 1.0).mean(0)
