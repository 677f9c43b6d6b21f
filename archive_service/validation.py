"""Checks for values entering an archive; every failure is a ValueError naming the field.

ValueError is used even for wrong types so callers (and the archive's own loader) can catch a
single exception type for "this input is not acceptable".
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from pdo.wire.keys import key_safe

from .elite import ORIGINS


def check_int(value: Any, name: str, *, minimum: int | None = None) -> int:
    """A Python or numpy integer (not bool), optionally ``>= minimum``; returned as ``int``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValueError(f"{name} must be an int, got {type(value).__name__}")
    value = int(value)
    if minimum is not None and value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return value


def check_finite_float(value: Any, name: str) -> float:
    """A real scalar (Python, numpy, 0-d array or 0-d tensor; not bool) that is finite."""
    if isinstance(value, bool | np.bool_):
        raise ValueError(f"{name} must be a real number, got bool")
    try:
        array = np.asarray(value)
    except Exception:  # e.g. a CUDA tensor or an object numpy cannot read
        raise ValueError(f"{name} must be a real number, got {type(value).__name__}") from None
    if array.ndim != 0 or array.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be a real scalar, got {type(value).__name__} {array.dtype}")
    result = float(array)
    if not math.isfinite(result):
        raise ValueError(f"{name} must be finite, got {result}")
    return result


def check_descriptor(value: Any, name: str = "descriptor") -> tuple[float, ...]:
    """A non-empty 1-D sequence of finite reals -> tuple of floats, shape ``(D,)``."""
    if isinstance(value, str | bytes):
        raise ValueError(f"{name} must be a 1-D sequence of numbers, got {type(value).__name__}")
    try:
        array = np.asarray(value)
    except Exception:  # ragged nesting, CUDA tensors, ...
        raise ValueError(f"{name} must be a 1-D sequence of numbers, got {value!r:.80}") from None
    if array.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {array.shape}")
    if array.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be numeric, got dtype {array.dtype}")
    if array.size == 0:
        raise ValueError(f"{name} must not be empty")
    array = array.astype(np.float64)
    if not np.isfinite(array).all():
        raise ValueError(f"{name} must be finite, got {array.tolist()}")
    return tuple(float(v) for v in array)


def check_origin(value: Any) -> str:
    if not isinstance(value, str) or value not in ORIGINS:
        raise ValueError(f"origin must be one of {ORIGINS}, got {value!r}")
    return value


def check_elite_id(value: Any) -> str:
    """A non-empty key-safe str: an elite id is a key chunk and a file name (``pdo archive export``)."""
    if not isinstance(value, str) or not value or len(value) > 128:
        raise ValueError(f"elite_id must be a non-empty str of at most 128 characters, got {value!r:.140}")
    return key_safe(value, "elite_id")


def check_ranges(
    dims: Sequence[Any], ranges: Sequence[Any]
) -> tuple[tuple[int, ...], tuple[tuple[float, float], ...]]:
    """Grid shape: positive int ``dims`` and one finite ``(low, high)`` with low < high per dim."""
    if isinstance(dims, str | bytes) or not isinstance(dims, Sequence | np.ndarray):
        raise ValueError(f"dims must be a sequence of positive ints, got {dims!r}")
    if isinstance(ranges, str | bytes) or not isinstance(ranges, Sequence | np.ndarray):
        raise ValueError(f"ranges must be a sequence of (low, high) pairs, got {ranges!r}")
    if len(dims) == 0:
        raise ValueError("dims must not be empty")
    if len(dims) != len(ranges):
        raise ValueError(
            f"dims (length {len(dims)}) and ranges (length {len(ranges)}) must have the same length"
        )
    clean_dims = tuple(check_int(d, f"dims[{i}]", minimum=1) for i, d in enumerate(dims))
    clean_ranges = []
    for i, pair in enumerate(ranges):
        if isinstance(pair, str | bytes) or not isinstance(pair, Sequence | np.ndarray) or len(pair) != 2:
            raise ValueError(f"ranges[{i}] must be a (low, high) pair, got {pair!r}")
        low = check_finite_float(pair[0], f"ranges[{i}] low")
        high = check_finite_float(pair[1], f"ranges[{i}] high")
        if not low < high:
            raise ValueError(f"ranges[{i}] needs low < high, got ({low}, {high})")
        clean_ranges.append((low, high))
    return clean_dims, tuple(clean_ranges)
