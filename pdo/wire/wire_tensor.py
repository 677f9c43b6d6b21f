"""A tensor as it crosses a process boundary: dtype name, shape and little-endian raw bytes.

:class:`WireTensor` is the field type of every message that carries weights, optimiser state,
normaliser statistics or observations (:mod:`pdo.wire.protocol`); every check of its bytes is
``codec.tensor_view``'s. A received frame's tensors are checked once, as the frame is read
(:func:`checked_tensor`), and a message then takes them as they are.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, StrictInt, model_validator

from pdo.wire import codec

MAX_TENSORS_PER_DICT = 4096


class WireTensor(BaseModel):
    """One tensor: dtype name, shape and raw little-endian bytes, checked on construction."""

    model_config = ConfigDict(extra="forbid", frozen=True, arbitrary_types_allowed=True)

    dtype: str
    shape: list[StrictInt]  # no 2.0 or True for a dimension
    # bytes, or a read-only view into a received frame (no copy of a large state on decode)
    data: Annotated[bytes, Field(strict=True)] | memoryview

    @model_validator(mode="wrap")
    @classmethod
    def _validate(cls, value: Any, handler: Any) -> WireTensor:
        if isinstance(value, cls):
            # already checked when it was built, and frozen since: embedding a tensor in a message
            # must not pay for a second finiteness pass over megabytes of weights
            return value
        tensor = handler(value)
        try:
            tensor._view()
        except codec.CodecError as exc:
            raise ValueError(str(exc)) from None
        return tensor

    def _view(self, check_finite: bool = True) -> np.ndarray:
        return codec.tensor_view(self.dtype, list(self.shape), self.data, check_finite=check_finite)

    @classmethod
    def from_array(cls, value: Any) -> WireTensor:
        return cls(**codec.tensor_to_parts(value))

    def to_numpy(self, copy: bool = True) -> np.ndarray:
        """A native-endian array; ``copy=False`` gives a read-only view of the message's bytes
        (no second copy of a large state the receiver only stores). Validated on construction."""
        view = self._view(check_finite=False)
        return view.astype(np.dtype(self.dtype), copy=True) if copy else view


TensorDict = dict[str, WireTensor]


def tensor_dict(tensors: Mapping[str, Any]) -> TensorDict:
    """``{name: array or tensor}`` -> ``{name: WireTensor}``."""
    return {str(k): WireTensor.from_array(v) for k, v in tensors.items()}


def numpy_dict(tensors: Mapping[str, WireTensor], copy: bool = True) -> dict[str, np.ndarray]:
    return {k: v.to_numpy(copy) for k, v in tensors.items()}


def check_tensor_dict(tensors: TensorDict, what: str) -> TensorDict:
    if len(tensors) > MAX_TENSORS_PER_DICT:
        raise ValueError(f"{what} holds {len(tensors)} tensors; the limit is {MAX_TENSORS_PER_DICT}")
    if any(not k for k in tensors):
        raise ValueError(f"{what}: tensor names must be non-empty")
    return tensors


def checked_tensor(dtype: Any, shape: Any, data: memoryview) -> WireTensor:
    """A frame's tensor checked once, as it is read, by the same ``codec.tensor_view`` that
    WireTensor's validator calls: the message's validation then takes it as it is (a learner's
    state is 25 tensors, and their validation was half of the archive's work on a submission)."""
    codec.tensor_view(dtype, shape, data)
    return WireTensor.model_construct(dtype=dtype, shape=shape, data=data)
