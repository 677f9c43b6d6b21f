"""The binary wire frame: a msgpack header, then each tensor's raw bytes at an aligned offset.

msgpack copies every byte string out of a payload; a 1 MB learner state is then copied once more
than it needs to be on every hop. A frame keeps tensors out of msgpack: the receiver reads the
header, and each tensor's ``data`` is a read-only ``memoryview`` into the received ``bytes``.

Layout (all integers little-endian)::

    0   magic  b"PDOF"
    4   u16    frame version (``FRAME_VERSION``)
    6   u16    alignment of the tensor offsets (``ALIGN``)
    8   u32    header length H
    12  header msgpack of the message dump; each tensor is ``{"dtype", "shape", "$frame": [offset, nbytes]}``
    ..  zero padding to the next multiple of ALIGN
    ..  the tensors' bytes in the order of the header, each at a multiple of ALIGN, zero-padded
        between; the frame ends where the last tensor ends

A frame is canonical: :func:`read_frame` refuses any other arrangement by name (truncated, a
misaligned, out-of-range or overlapping offset, a gap, trailing bytes), so a frame has one
encoding and a hostile one cannot make tensors alias each other or the header.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any

from pdo.wire import codec

MAGIC = b"PDOF"
FRAME_VERSION = 1
ALIGN = 64
PREFIX = struct.Struct("<4sHHI")
REF_KEY = "$frame"
_TENSOR_KEYS = {"dtype", "shape", "data"}
_REF_KEYS = {"dtype", "shape", REF_KEY}


class FrameError(ValueError):
    """A payload that is not a well-formed frame."""


def _align(offset: int) -> int:
    return -(-offset // ALIGN) * ALIGN


def _is_tensor(value: Any) -> bool:
    return type(value) is dict and value.keys() == _TENSOR_KEYS and isinstance(value["data"], bytes | memoryview)


def _strip(value: Any, blobs: list, refs: list) -> Any:
    """The dump with every tensor's data replaced by a reference, kept in ``refs`` to fill in."""
    if _is_tensor(value):
        blobs.append(value["data"])
        refs.append({"dtype": value["dtype"], "shape": value["shape"], REF_KEY: None})
        return refs[-1]
    if type(value) is dict:
        if REF_KEY in value:
            raise TypeError(f"the key {REF_KEY!r} is reserved for the frame's tensor references")
        return {k: _strip(v, blobs, refs) if type(v) in _NESTED else v for k, v in value.items()}
    return [_strip(v, blobs, refs) if type(v) in _NESTED else v for v in value]


_NESTED = (dict, list, tuple)


def _extra_int_bytes(value: int) -> int:
    """msgpack's bytes for a non-negative int beyond the one of a positive fixint."""
    return 0 if value < 128 else 1 if value < 256 else 2 if value < 2**16 else 4 if value < 2**32 else 8


def write_frame(dump: dict) -> bytes:
    """A message dump (plain values; tensors as ``{"dtype", "shape", "data"}``) -> frame bytes."""
    blobs: list = []
    refs: list[dict] = []
    header_value = _strip(dump, blobs, refs)
    # the offsets depend on the header's length and it on them: packed with offsets of 0 (one byte
    # each), the header grows by each offset's extra msgpack bytes; from there the tensors' start
    # only moves up, so a few passes over the offsets find it, and the header is packed once more
    for ref, blob in zip(refs, blobs, strict=True):
        ref[REF_KEY] = [0, len(blob)]
    base = len(codec.pack_small(header_value))
    start, size = _align(PREFIX.size + base), base
    while True:
        offsets, cursor = [], start
        for blob in blobs:
            offsets.append(cursor)
            cursor = _align(cursor + len(blob))
        size = base + sum(_extra_int_bytes(offset) for offset in offsets)
        if _align(PREFIX.size + size) == start:
            break
        start = _align(PREFIX.size + size)
    for ref, offset in zip(refs, offsets, strict=True):
        ref[REF_KEY][0] = offset
    header = codec.pack_small(header_value)
    if len(header) != size:
        raise AssertionError(f"frame header of {len(header)} bytes, {size} computed")
    parts = [PREFIX.pack(MAGIC, FRAME_VERSION, ALIGN, len(header)), header]
    position = PREFIX.size + len(header)
    for ref, blob in zip(refs, blobs, strict=True):
        offset = ref[REF_KEY][0]
        parts += [bytes(offset - position), blob]
        position = offset + len(blob)
    return b"".join(parts)


def is_frame(data: bytes | memoryview) -> bool:
    return bytes(data[:4]) == MAGIC


#: what a tensor reference becomes: called with its dtype, shape and read-only data view
TensorMaker = Callable[[Any, Any, memoryview], Any]


def _tensor_parts(dtype: Any, shape: Any, data: memoryview) -> dict:
    return {"dtype": dtype, "shape": shape, "data": data}


def read_frame(data: bytes, *, max_bytes: int = codec.MAX_MESSAGE_BYTES, tensor: TensorMaker = _tensor_parts) -> dict:
    """Frame bytes -> the message dump, each tensor ``tensor(dtype, shape, data)``: by default
    ``{"dtype", "shape", "data"}`` with ``data`` a read-only memoryview of ``data``. Anything
    malformed raises :class:`FrameError` naming what; what ``tensor`` raises goes through."""
    if not isinstance(data, bytes):
        raise FrameError(f"a frame is read from bytes, got {type(data).__name__}")
    if len(data) > max_bytes:
        raise FrameError(f"payload of {len(data)} bytes exceeds the limit of {max_bytes}")
    if len(data) < PREFIX.size:
        raise FrameError(f"truncated frame: {len(data)} bytes, the prefix alone is {PREFIX.size}")
    magic, version, align, header_size = PREFIX.unpack_from(data)
    if magic != MAGIC:
        raise FrameError(f"not a PDO frame (magic {magic!r})")
    if version != FRAME_VERSION or align != ALIGN:
        raise FrameError(f"frame version {version} (alignment {align}); this build reads version "
                         f"{FRAME_VERSION} (alignment {ALIGN})")
    header_end = PREFIX.size + header_size
    if header_end > len(data):
        raise FrameError(f"truncated frame: the header needs {header_size} bytes, {len(data) - PREFIX.size} follow")
    try:
        dump = codec.unpack(data[PREFIX.size:header_end], max_bytes=max_bytes)
    except codec.CodecError as exc:
        raise FrameError(f"frame header: {exc}") from None
    if type(dump) is not dict:
        raise FrameError(f"a frame header is a map, got {type(dump).__name__}")
    spans: list[tuple[int, int]] = []
    view = memoryview(data)
    dump = _resolve(dump, view, spans, 0, tensor)
    _check_layout(spans, header_end, len(data))
    return dump


def _resolve(value: Any, view: memoryview, spans: list, depth: int, tensor: TensorMaker) -> Any:
    if depth > 64:
        raise FrameError("frame header nested too deep")
    if type(value) is dict:
        if REF_KEY in value:
            if value.keys() != _REF_KEYS:
                raise FrameError(f"a tensor reference holds exactly {sorted(_REF_KEYS)}, got {sorted(value)}")
            span = value[REF_KEY]
            offset, nbytes = span if type(span) is list and len(span) == 2 else (None, None)
            if type(offset) is not int or type(nbytes) is not int or offset < 0 or nbytes < 0:
                raise FrameError(f"a tensor reference is [offset, nbytes] of non-negative ints, got {span!r}")
            if offset % ALIGN:
                raise FrameError(f"misaligned tensor offset {offset} (a multiple of {ALIGN} is required)")
            if offset + nbytes > len(view):
                raise FrameError(f"tensor bytes [{offset}, {offset + nbytes}) out of range of a "
                                 f"{len(view)}-byte frame (truncated?)")
            spans.append((offset, nbytes))
            return tensor(value["dtype"], value["shape"], view[offset:offset + nbytes].toreadonly())
        return {k: _resolve(v, view, spans, depth + 1, tensor) if type(v) in _NESTED else v for k, v in value.items()}
    if type(value) is list:
        return [_resolve(v, view, spans, depth + 1, tensor) if type(v) in _NESTED else v for v in value]
    return value


def _check_layout(spans: list[tuple[int, int]], header_end: int, size: int) -> None:
    """The tensors in header order, each at the first aligned offset after the previous one."""
    expected = _align(header_end)
    for offset, nbytes in spans:
        if offset < expected:
            raise FrameError(f"tensor bytes at {offset} overlap the header or the previous tensor "
                             f"(which end before {expected})")
        if offset != expected:
            raise FrameError(f"a gap before the tensor at {offset} (expected at {expected})")
        expected = _align(offset + nbytes)
    end = spans[-1][0] + spans[-1][1] if spans else header_end
    if size != end:
        raise FrameError(f"{size - end} bytes after the frame's end at {end}" if size > end else "truncated frame")
