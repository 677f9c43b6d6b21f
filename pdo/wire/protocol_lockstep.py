"""The DvD lockstep's wire messages (docs/methods/dvd.md), split from pdo/wire/protocol.py for its size;
its users import them from :mod:`pdo.wire.protocol`, which registers them on import."""

from __future__ import annotations

import math
from typing import ClassVar

from pydantic import Field, field_validator

from pdo.wire.protocol import Message, _finite
from pdo.wire.wire_tensor import TensorDict, WireTensor, check_tensor_dict

# ---------------------------------------------------------------- DvD lockstep
# One minibatch step of the DvD methods, two exchanges (docs/methods/dvd.md): every learner sends
# its raw minibatch observations; the hub draws the shared states from their union and sends them
# with lambda; every learner sends its actor's outputs on them; the hub sends each its gradient.

MAX_LOCKSTEP_ROWS = 65536


def _observation_rows(value: WireTensor, name: str) -> WireTensor:
    if len(value.shape) != 2 or not 1 <= value.shape[0] <= MAX_LOCKSTEP_ROWS:
        raise ValueError(f"{name} must have shape (rows, obs_dim) with 1 <= rows <= {MAX_LOCKSTEP_ROWS}, "
                         f"got {value.shape}")
    return value


class LockstepObs(Message):
    """Learner -> hub: the raw (unnormalised) observations of its next minibatch, shape (N, obs_dim)."""

    TYPE: ClassVar[str] = "lockstep_obs"
    learner: int = Field(ge=0, le=1_000_000)
    seq: int = Field(ge=0, description="The learner's own request counter (matches the hub's answer).")
    obs: WireTensor
    grad_norms: tuple[float, float] | None = Field(
        None, description="Its previous step's actor-gradient norms: the (1 - lambda) PPO term, the joint term "
        "(issue 25's diagnostic; None before the first step).")

    @field_validator("grad_norms")
    @classmethod
    def _finite_norms(cls, value: tuple[float, float] | None) -> tuple[float, float] | None:
        if value is not None and not all(math.isfinite(v) and v >= 0 for v in value):
            raise ValueError("grad_norms must be finite and non-negative")
        return value

    @field_validator("obs")
    @classmethod
    def _rows(cls, value: WireTensor) -> WireTensor:
        return _observation_rows(value, "obs")


class LockstepStates(Message):
    """Hub -> learners: the step's shared raw states and lambda, for the members it lists."""

    TYPE: ClassVar[str] = "lockstep_states"
    step: int = Field(ge=0)
    weight: float = Field(ge=0, le=1, description="lambda: the joint term's weight; the PPO loss gets 1 - lambda.")
    members: list[tuple[int, int]] = Field(max_length=4096, description="(learner index, the seq of the request "
                                           "this step answers) per member.")
    states: WireTensor

    @field_validator("states")
    @classmethod
    def _rows(cls, value: WireTensor) -> WireTensor:
        return _observation_rows(value, "states")


class LockstepOutputs(Message):
    """Learner -> hub: its actor's outputs on the step's states (means [and stds], or probs), (S, A) each."""

    TYPE: ClassVar[str] = "lockstep_outputs"
    learner: int = Field(ge=0, le=1_000_000)
    step: int = Field(ge=0)
    outputs: TensorDict

    @field_validator("outputs")
    @classmethod
    def _outputs(cls, value: TensorDict) -> TensorDict:
        check_tensor_dict(value, "outputs")
        if not value or any(len(t.shape) != 2 for t in value.values()):
            raise ValueError("outputs must be one or more (states, actions) tensors")
        return value


class LockstepGrads(Message):
    """Hub -> one learner: d(-lambda det) / d(its outputs); empty when it was left out of the step."""

    TYPE: ClassVar[str] = "lockstep_grads"
    step: int = Field(ge=0)
    det: float | None = Field(None, description="det(beta K + (1 - beta) I) over the step's members.")
    members: list[int] = Field(default_factory=list, description="The learners in the step's determinant.")
    grads: TensorDict = Field(default_factory=dict)

    @field_validator("det")
    @classmethod
    def _finite_det(cls, value: float | None) -> float | None:
        return _finite(value, "det")

    @field_validator("grads")
    @classmethod
    def _grads(cls, value: TensorDict) -> TensorDict:
        return check_tensor_dict(value, "grads")
