"""Whether an agent's values make sense, beyond its layout (pure numpy; issue 29, item 2).

:class:`pdo.agent.schema.AgentSchema` checks names, shapes and dtypes; an agent of the right
layout can still hold values no learner produces and every role then fails on: a normaliser that
never counted (``count = 0``: its ``load_state_dict`` raises), weights of 3e38 (the policies'
outputs overflow and the diversity kernel is NaN), a negative Adam second moment (NaN steps). The
wire already refuses NaN and infinity (``codec.tensor_view``); these bounds are far outside what
training gives (a trained dogfight agent's weights stay below 1, its Adam moments below 1e-2), so
no real agent is refused.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .layout import LOG_STD

WEIGHT_BOUND = 1e4  # |network weight| and |Adam first moment|
LOG_STD_RANGE = (-20.0, 10.0)  # a Gaussian policy's log std (std 2e-9 .. 2.2e4)
SECOND_MOMENT_MAX = 1e8  # Adam's exp_avg_sq (>= 0)
STEP_MAX = 1e12  # Adam's step count (>= 0)
LR_MAX = 1.0  # a learning rate (> 0)
STAT_BOUND = 1e30  # |mean|, variance and running return of a normaliser
COUNT_MAX = 1e18  # a normaliser's count (> 0)


def _array(value: Any) -> np.ndarray:
    """An ndarray of a state's value: a WireTensor is read in place (no copy)."""
    return value.to_numpy(copy=False) if hasattr(value, "to_numpy") else np.asarray(value)


def _within(name: str, array: np.ndarray, low: float, high: float, what: str = "") -> None:
    if array.size and (float(array.min()) < low or float(array.max()) > high):
        values = f"[{float(array.min()):.3g}, {float(array.max()):.3g}]"
        raise ValueError(f"tensor {name!r} holds values in {values}, outside {what or f'[{low:g}, {high:g}]'}")


def _rule(name: str) -> tuple[float, float, str] | None:
    """(low, high, wording) for a tensor's values, by its name; None: not checked (bytes, counters)."""
    section, _, rest = name.partition(".")
    slot = rest.rsplit(".", 1)[-1]
    if name == LOG_STD:
        return (*LOG_STD_RANGE, f"the log std range [{LOG_STD_RANGE[0]:g}, {LOG_STD_RANGE[1]:g}]")
    if section in ("policy", "value"):
        return -WEIGHT_BOUND, WEIGHT_BOUND, f"the weight bound +-{WEIGHT_BOUND:g}"
    if section in ("obs_norm", "reward_norm"):
        if slot == "count":
            return np.nextafter(0.0, 1.0), COUNT_MAX, f"(0, {COUNT_MAX:g}]: a count must be > 0"
        if slot == "var":
            return 0.0, STAT_BOUND, f"[0, {STAT_BOUND:g}]: a variance must be >= 0"
        return -STAT_BOUND, STAT_BOUND, f"+-{STAT_BOUND:g}"
    if section == "counters":
        return 0.0, np.inf, "[0, inf): a counter must be >= 0"
    if slot == "lr":
        return np.nextafter(0.0, 1.0), LR_MAX, f"(0, {LR_MAX:g}]: a learning rate must be > 0"
    if slot == "exp_avg":
        return -WEIGHT_BOUND, WEIGHT_BOUND, f"the moment bound +-{WEIGHT_BOUND:g}"
    if slot == "exp_avg_sq":
        return 0.0, SECOND_MOMENT_MAX, f"[0, {SECOND_MOMENT_MAX:g}]: a second moment must be >= 0"
    if slot == "step":
        return 0.0, STEP_MAX, f"[0, {STEP_MAX:g}]"
    return None


def check_values(state: Mapping[str, Any]) -> None:
    """ValueError naming the first tensor of ``state`` whose values make no sense (see the module)."""
    for name, value in state.items():
        rule = _rule(name)
        if rule is not None:
            _within(name, _array(value), *rule)
