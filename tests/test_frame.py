"""The framed wire format (pdo/wire/frame.py): round trips with tensors read in place, and refusal, by
name, of every truncation, of misaligned, out-of-range and overlapping offsets, of gaps and
trailing bytes, and of an older build's unframed messages."""

import contextlib
import struct

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pdo.wire import codec, frame, protocol
from pdo.wire.protocol import AgentSubmission, EliteInfo, ProtocolError, SubmitReply, decode, encode

DTYPES = ["float16", "float32", "float64", "int8", "int16", "int32", "int64", "uint8", "bool"]


def _submission(arrays):
    return AgentSubmission(request_id="r1", info=EliteInfo(id="e1", fitness=2.5), state=protocol.tensor_dict(arrays))


@st.composite
def tensor_dicts(draw):
    names = draw(st.lists(st.text("abcdefgh._", min_size=1, max_size=12), min_size=0, max_size=6, unique=True))
    arrays = {}
    for name in names:
        dtype = draw(st.sampled_from(DTYPES))
        shape = draw(st.lists(st.integers(0, 7), max_size=3))
        values = np.random.default_rng(draw(st.integers(0, 2**32 - 1))).integers(0, 100, size=shape)
        arrays[name] = values.astype(dtype)
    return arrays


@settings(max_examples=60, deadline=None)
@given(tensor_dicts())
def test_round_trip_reads_every_tensor_in_place_at_an_aligned_offset(arrays):
    message = _submission(arrays)
    data = encode(message)
    back = decode(data, AgentSubmission)
    assert back == message
    base = np.frombuffer(data, np.uint8).ctypes.data
    for name, array in arrays.items():
        tensor = back.state[name]
        assert tensor.data.obj is data and tensor.data.readonly
        view = np.frombuffer(tensor.data, np.uint8)
        if view.size:
            assert (view.ctypes.data - base) % frame.ALIGN == 0
        np.testing.assert_array_equal(tensor.to_numpy(), array)
    assert encode(back) == data  # one encoding per message


def test_hand_worked_layout():
    data = encode(_submission({"w": np.arange(3, dtype=np.float32), "b": np.ones(1, np.int64)}))
    magic, version, align, header_size = struct.unpack_from("<4sHHI", data)
    assert (magic, version, align) == (b"PDOF", 1, 64)
    header = msgpack.unpackb(data[12:12 + header_size])
    first = -(-(12 + header_size) // 64) * 64
    assert header["state"]["w"]["$frame"] == [first, 12] and header["state"]["b"]["$frame"] == [first + 64, 8]
    assert len(data) == first + 64 + 8
    assert data[first:first + 12] == np.arange(3, dtype=np.float32).tobytes()
    assert data[12 + header_size:first] == bytes(first - 12 - header_size)  # zero padding


def test_every_truncation_is_refused():
    data = encode(_submission({"w": np.arange(6, dtype=np.float32), "b": np.zeros(0, np.float32)}))
    for cut in range(len(data)):
        with pytest.raises(ProtocolError):
            decode(data[:cut])


def _frame(header: dict, body: bytes, header_size: int | None = None) -> bytes:
    packed = msgpack.packb(header, use_bin_type=True)
    prefix = struct.pack("<4sHHI", b"PDOF", 1, 64, len(packed) if header_size is None else header_size)
    return prefix + packed + body


def _header(spans):
    info = EliteInfo(id="e1", fitness=2.5).model_dump()
    state = {f"t{i}": {"dtype": "uint8", "shape": [n], "$frame": [offset, n]} for i, (offset, n) in enumerate(spans)}
    return {"type": "agent_submission", "schema_version": protocol.SCHEMA_VERSION, "request_id": "r1",
            "info": info, "state": state, "parent": None}


def _start(spans) -> int:
    """Where the tensors begin for this header (its size does not depend on the offsets' values
    once every offset packs to the same width, as 64..65535 do)."""
    size = len(msgpack.packb(_header(spans), use_bin_type=True))
    return -(-(12 + size) // 64) * 64


def test_a_hand_built_canonical_frame_decodes():
    probe = [(64 * 4, 8), (64 * 5, 8)]
    start = _start(probe)
    spans = [(start, 8), (start + 64, 8)]
    header = _header(spans)
    pad = start - 12 - len(msgpack.packb(header, use_bin_type=True))
    data = _frame(header, bytes(pad) + bytes(range(8)) + bytes(56) + bytes(range(8, 16)))
    message = decode(data, AgentSubmission)
    assert message.state["t1"].to_numpy().tolist() == list(range(8, 16))


@pytest.mark.parametrize("case, reason", [
    ("misaligned", "misaligned tensor offset"),
    ("out_of_range", "out of range"),
    ("overlap_previous", "overlap"),
    ("overlap_header", "overlap"),
    ("gap", "a gap before"),
    ("trailing", "after the frame's end"),
    ("header_size", "truncated frame"),
    ("negative", "non-negative ints"),
    ("extra_key", "a tensor reference holds exactly"),
])
def test_hostile_layouts_are_refused_by_name(case, reason):
    probe = [(64 * 4, 8), (64 * 5, 8)]
    start = _start(probe)
    spans = {"misaligned": [(start, 8), (start + 65, 8)],
             "out_of_range": [(start, 8), (start + 64, 4096)],
             "overlap_previous": [(start, 8), (start, 8)],
             "overlap_header": [(start - 64, 8), (start, 8)],
             "gap": [(start, 8), (start + 128, 8)],
             }.get(case, [(start, 8), (start + 64, 8)])
    header = _header(spans)
    if case == "negative":
        header["state"]["t0"]["$frame"] = [-1, 8]
    if case == "extra_key":
        header["state"]["t0"]["data"] = b"x"
    packed = msgpack.packb(header, use_bin_type=True)
    ends = [o + n for o, n in (probe if case == "out_of_range" else spans)]
    body = bytes(max(ends) - 12 - len(packed))
    if case == "gap":
        body = body[:-8]
        body += bytes(8)
    if case == "trailing":
        body += b"\0"
    data = _frame(header, body, header_size=len(packed) + 10**6 if case == "header_size" else None)
    with pytest.raises(ProtocolError, match=reason):
        decode(data)


def test_an_older_builds_unframed_message_is_refused_naming_both_versions():
    old = {"type": "agent_submission", "schema_version": 4, "request_id": "r1",
           "info": EliteInfo(id="e1", fitness=2.5).model_dump(),
           "state": {"w": codec.tensor_to_parts(np.ones(2, np.float32))}, "parent": None}
    with pytest.raises(ProtocolError, match=r"schema_version 4.*older build.*schema_version 5 to 5"):
        decode(msgpack.packb(old, use_bin_type=True))
    with pytest.raises(ProtocolError, match="frame version 2"):
        decode(struct.pack("<4sHHI", b"PDOF", 2, 64, 0))


def test_the_reference_key_is_reserved_in_what_is_sent():
    with pytest.raises(TypeError, match="reserved"):
        frame.write_frame({"type": "x", "state": {"$frame": {"a": 1}}})


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=400))
def test_random_bytes_after_the_magic_raise_nothing_but_protocol_errors(tail):
    with contextlib.suppress(ProtocolError):
        decode(b"PDOF" + tail)


@settings(max_examples=100, deadline=None)
@given(st.data())
def test_flipped_bytes_of_a_real_frame_raise_nothing_but_protocol_errors(data):
    reply = data.draw(st.booleans())
    message = SubmitReply(request_id="r", elite_id="e", inserted=True) if reply else \
        _submission({"w": np.ones(4, np.float32)})
    payload = bytearray(encode(message))
    for _ in range(data.draw(st.integers(1, 4))):
        payload[data.draw(st.integers(0, len(payload) - 1))] = data.draw(st.integers(0, 255))
    with contextlib.suppress(ProtocolError):
        decode(bytes(payload))
