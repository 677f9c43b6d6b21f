"""The only place that calls msgpack: bytes <-> Python values, tensors as dtype + shape + raw bytes.

Nothing here ever unpickles. Tensors travel as little-endian raw bytes with an explicit dtype and
shape, and decoding checks every one of those (allowed dtype, non-negative shape, byte count,
size limit, finiteness) before a numpy array is built from them.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from typing import Any

import msgpack
import numpy as np


def _torch():
    """torch if the process already imported it: a torch tensor cannot exist otherwise, and light
    clients (``pdo status``) start in a fraction of a second without it."""
    return sys.modules.get("torch")

#: dtypes that may cross a process boundary (little-endian numpy names).
ALLOWED_DTYPES = ("float16", "float32", "float64", "int8", "int16", "int32", "int64", "uint8", "bool")
_LITTLE_DTYPES = {name: np.dtype(name).newbyteorder("<") for name in ALLOWED_DTYPES}
#: default upper bound for one tensor and for one whole message (bytes).
MAX_TENSOR_BYTES = 512 * 1024 * 1024
MAX_MESSAGE_BYTES = 1024 * 1024 * 1024
#: tag of an encoded tensor inside a generic value (archive files, agent payloads).
TENSOR_TAG = "$tensor"


class CodecError(ValueError):
    """Raised for any payload that is not a well-formed PDO encoding."""


def tensor_to_parts(value: Any) -> dict[str, Any]:
    """Encode a numpy array or torch tensor as ``{"dtype", "shape", "data"}`` (little-endian)."""
    torch = _torch()
    if torch is not None and isinstance(value, torch.Tensor):
        value = value.detach().cpu().numpy()
    array = np.asarray(value)
    name = array.dtype.name
    if name not in ALLOWED_DTYPES:
        raise CodecError(f"dtype {name!r} cannot be sent; allowed: {', '.join(ALLOWED_DTYPES)}")
    little = np.ascontiguousarray(array, dtype=array.dtype.newbyteorder("<"))
    return {"dtype": name, "shape": list(array.shape), "data": little.tobytes()}


def tensor_view(dtype: Any, shape: Any, data: Any, *, name: str = "tensor", max_bytes: int = MAX_TENSOR_BYTES,
                check_finite: bool = True) -> np.ndarray:
    """The one validation of a tensor from outside: allowed dtype, non-negative int shape, byte
    count, size limit, finiteness. Returns a read-only little-endian view of ``data``."""
    # every received tensor passes here (25 per learner state): plain loops and a dict, no generators
    np_dtype = _LITTLE_DTYPES.get(dtype) if type(dtype) is str else None
    if np_dtype is None:
        raise CodecError(f"{name}: dtype {dtype!r} is not allowed")
    # bool is an int to Python (True would be a dimension of 1); a float dimension is a malformed sender
    if type(shape) is not list and type(shape) is not tuple:
        raise CodecError(f"{name}: shape must be a list of non-negative ints, got {shape!r}")
    for d in shape:
        if type(d) is not int or d < 0:
            raise CodecError(f"{name}: shape must be a list of non-negative ints, got {shape!r}")
    if isinstance(data, memoryview) and not (data.contiguous and data.format == "B" and data.ndim == 1):
        raise CodecError(f"{name}: data must be a flat byte buffer")
    if not isinstance(data, bytes | bytearray | memoryview):
        raise CodecError(f"{name}: data must be bytes")
    expected = math.prod(shape) * np_dtype.itemsize
    if expected > max_bytes:
        raise CodecError(f"{name}: {expected} bytes exceeds the limit of {max_bytes}")
    if len(data) != expected:
        raise CodecError(f"{name}: shape {list(shape)} of {dtype} needs {expected} bytes, got {len(data)}")
    view = np.frombuffer(data, dtype=np_dtype).reshape(shape)
    if check_finite and np_dtype.kind == "f" and np.count_nonzero(np.isfinite(view)) != view.size:
        raise CodecError(f"{name}: contains NaN or infinite values")
    return view


def tensor_from_parts(
    parts: Mapping[str, Any],
    *,
    name: str = "tensor",
    max_bytes: int = MAX_TENSOR_BYTES,
    require_finite: bool = True,
) -> np.ndarray:
    """Decode and validate the output of :func:`tensor_to_parts`; returns a writable numpy array."""
    if not isinstance(parts, Mapping) or set(parts) != {"dtype", "shape", "data"}:
        raise CodecError(f"{name}: a tensor needs exactly the keys dtype, shape, data")
    view = tensor_view(parts["dtype"], parts["shape"], parts["data"], name=name, max_bytes=max_bytes,
                       check_finite=require_finite)
    return view.astype(np.dtype(parts["dtype"]), copy=True)


# ---------------------------------------------------------------- generic values (agents, files)


def _is_tensor(value: Any) -> bool:
    torch = _torch()
    return isinstance(value, np.ndarray) or (torch is not None and isinstance(value, torch.Tensor))


def encode_value(value: Any) -> Any:
    """Turn a nested value of plain types and tensors into msgpack-ready plain types.

    Supported: None, bool, int, float, str, bytes, list/tuple, dict with str keys, numpy arrays,
    numpy scalars and torch tensors. Anything else raises ``TypeError`` naming the type.
    """
    if value is None or isinstance(value, bool | int | float | str | bytes):
        return value
    if isinstance(value, np.generic):
        return value.item()
    if _is_tensor(value):
        return {TENSOR_TAG: tensor_to_parts(value)}
    if isinstance(value, list | tuple):
        return [encode_value(v) for v in value]
    if isinstance(value, Mapping):
        if not all(isinstance(k, str) for k in value):
            raise TypeError("only dicts with str keys can be encoded")
        if TENSOR_TAG in value:
            raise TypeError(f"the key {TENSOR_TAG!r} is reserved")
        return {k: encode_value(v) for k, v in value.items()}
    raise TypeError(f"cannot encode a value of type {type(value).__name__}")


def decode_value(value: Any) -> Any:
    """Inverse of :func:`encode_value`; tensors come back as numpy arrays."""
    if isinstance(value, list):
        return [decode_value(v) for v in value]
    if isinstance(value, dict):
        if TENSOR_TAG in value:
            if len(value) != 1:
                raise CodecError("a tagged tensor must be alone in its map")
            return tensor_from_parts(value[TENSOR_TAG], require_finite=False)
        return {k: decode_value(v) for k, v in value.items()}
    return value


# ---------------------------------------------------------------- msgpack


def _refuse_ext(code: int, data: bytes) -> Any:
    raise CodecError(f"msgpack extension type {code} is not part of the PDO encoding")


#: byte strings from this size on are spliced into the output instead of copied into msgpack's
#: growing buffer (which reallocates and copies a 1 MB tensor two or three times).
_SPLICE_BYTES = 32 * 1024
#: containers deeper than this are handed to msgpack whole (messages are 4 levels deep).
_SPLICE_DEPTH = 8


def _bin_header(size: int) -> bytes:
    if size < 2**8:
        return b"\xc4" + size.to_bytes(1, "big")
    if size < 2**16:
        return b"\xc5" + size.to_bytes(2, "big")
    return b"\xc6" + size.to_bytes(4, "big")


_BYTES = (bytes, bytearray)
_CONTAINERS = (dict, list, tuple)


def _spliced(obj: Any, packer: msgpack.Packer, depth: int) -> list | None:
    """The encoding of ``obj`` as pieces, its large byte strings pieces of their own; None when it
    holds none (msgpack then packs it whole, at C speed). Exact type checks keep the walk cheap:
    a subclass is packed whole, which is slower but gives the same bytes."""
    kind = type(obj)
    if kind in _BYTES:
        return [_bin_header(len(obj)), obj] if len(obj) >= _SPLICE_BYTES else None
    if kind not in _CONTAINERS or depth >= _SPLICE_DEPTH:
        return None
    if kind is dict and len(obj) == 3 and type(obj.get("data")) in _BYTES and "shape" in obj:
        # tensor parts, the common case: only "data" may need splicing, so no walk into the shape
        if len(obj["data"]) < _SPLICE_BYTES:
            return None
        parts = [packer.pack_map_header(3)]
        for key, value in obj.items():
            parts += [packer.pack(key), *([_bin_header(len(value)), value] if key == "data" else [packer.pack(value)])]
        return parts
    items = list(obj.items()) if kind is dict else [(None, value) for value in obj]
    children = [_spliced(value, packer, depth + 1) if type(value) in _CONTAINERS or type(value) in _BYTES else None
                for _, value in items]
    if not any(children):
        return None
    parts = [packer.pack_map_header(len(obj)) if kind is dict else packer.pack_array_header(len(obj))]
    for (key, value), child in zip(items, children, strict=True):
        if kind is dict:
            parts.append(packer.pack(key))
        parts += child if child is not None else [packer.pack(value)]
    return parts


def pack(obj: Any) -> bytes:
    """msgpack-encode plain types (use :func:`encode_value` first for tensors).

    The output is byte-identical to ``msgpack.packb(obj, use_bin_type=True)``; large byte strings
    are copied once, by the final join.
    """
    packer = msgpack.Packer(use_bin_type=True)
    parts = _spliced(obj, packer, 0)
    return packer.pack(obj) if parts is None else b"".join(parts)


def pack_small(obj: Any) -> bytes:
    """msgpack-encode a value without large byte strings (a frame's header): no splicing walk."""
    return msgpack.packb(obj, use_bin_type=True)


def unpack(data: bytes, *, max_bytes: int = MAX_MESSAGE_BYTES) -> Any:
    """msgpack-decode with limits; any malformed, truncated or foreign payload raises CodecError."""
    if not isinstance(data, bytes | bytearray | memoryview):
        raise CodecError(f"expected bytes, got {type(data).__name__}")
    if len(data) > max_bytes:
        raise CodecError(f"payload of {len(data)} bytes exceeds the limit of {max_bytes}")
    if len(data) == 0:
        raise CodecError("empty payload")
    try:
        return msgpack.unpackb(
            bytes(data), raw=False, strict_map_key=True, ext_hook=_refuse_ext, use_list=True
        )
    except CodecError:
        raise
    except Exception as exc:  # msgpack raises several unrelated types; all mean "not ours".
        raise CodecError(f"not a valid msgpack payload ({type(exc).__name__}: {exc})") from None
