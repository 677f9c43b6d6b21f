"""Every wire message round-trips; foreign, truncated, garbled and pickled payloads are refused."""

import pickle
import types
import typing

import msgpack
import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import array_shapes, arrays
from pydantic import BaseModel

from pdo.wire import codec, frame, protocol
from pdo.wire.keys import RunKeys
from pdo.wire.protocol import (
    AgentSubmission,
    EliteInfo,
    ProtocolError,
    StateSample,
    WireTensor,
    decode,
    encode,
    from_json,
    message_types,
    to_json,
)

_DTYPES = ["float32", "float64", "int64", "int32", "uint8", "bool", "float16"]
_names = st.text("abcdefghijklmnopqrstuvwxyz0123456789_./", min_size=1, max_size=20)
_finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@st.composite
def wire_tensors(draw, dims=None):
    dtype = draw(st.sampled_from(_DTYPES))
    shape = draw(array_shapes(min_dims=dims or 0, max_dims=dims or 3, min_side=0, max_side=4))
    elements = st.floats(-1e4, 1e4, width=16 if dtype == "float16" else 32) if "float" in dtype else None
    array = draw(arrays(np.dtype(dtype), shape, elements=elements))
    return WireTensor.from_array(array)


def _field_strategy(annotation, field=None):
    """A hypothesis strategy for one pydantic field annotation (the subset our messages use)."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin is typing.Annotated:  # constraints are checked by the model: candidates it refuses are dropped
        return _field_strategy(args[0], field)
    if origin in (typing.Union, types.UnionType):
        return st.one_of(*(_field_strategy(a) for a in args))
    if annotation is type(None):
        return st.none()
    if origin is typing.Literal:
        return st.sampled_from(args)
    if origin is list:
        return st.lists(_field_strategy(args[0]), max_size=3)
    if origin is tuple:
        return st.tuples(*(_field_strategy(a) for a in args))
    if origin is dict:
        return st.dictionaries(_names, _field_strategy(args[1], field), max_size=3)
    if annotation is WireTensor:  # these fields must be (rows, columns)
        return wire_tensors(dims=2) if field in ("obs", "states", "outputs") else wire_tensors()
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return _model_strategy(annotation)
    if annotation is bool:
        return st.booleans()
    if annotation is int:
        return st.integers(0, 2**40)
    if annotation is float:
        return _finite
    if annotation is str:
        return _names
    raise NotImplementedError(annotation)


_SPECIAL = {
    "coverage": st.floats(0, 1),
    "num_cells": st.integers(1, 10_000),
    "elapsed_s": st.floats(0, 1e6),
    "k": st.integers(1, 4096),
    "weight": st.floats(0, 1),
    "learner": st.integers(0, 1_000_000),
}


def _model_strategy(model):
    """Candidates for every field; those the model's own (cross-field) validators refuse are rejected."""
    fields = {
        name: _SPECIAL.get(name, _field_strategy(info.annotation, name))
        for name, info in model.model_fields.items()
        if name != "schema_version"
    }

    def build(kwargs):
        try:
            return model.model_validate(kwargs)
        except ValueError:
            return None

    return st.fixed_dictionaries(fields).map(build).filter(lambda m: m is not None)


@pytest.mark.parametrize("message_type", sorted(message_types()))
def test_every_message_round_trips(message_type):
    model = message_types()[message_type]

    @settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
    @given(message=_model_strategy(model))
    def check(message):
        data = encode(message)
        assert decode(data) == message
        assert decode(data, model) == message
        if model.JSON:
            assert from_json(to_json(message), model) == message

    check()


def test_tensor_bytes_are_little_endian_and_exact():
    array = np.arange(6, dtype=np.float32).reshape(2, 3)
    wire = WireTensor.from_array(torch.from_numpy(array))
    assert wire.shape == [2, 3] and wire.dtype == "float32"
    assert wire.data == array.astype("<f4").tobytes()
    big_endian = WireTensor.from_array(array.astype(">f4"))
    np.testing.assert_array_equal(big_endian.to_numpy(), array)
    assert big_endian.data == wire.data


def _submission():
    info = EliteInfo(id="a1", fitness=12.5, descriptor=[0.1, 0.9], origin="diversity", learner=2, step=100)
    state = protocol.tensor_dict({"policy.w": np.ones((3, 2), np.float32), "steps": np.array(7)})
    return AgentSubmission(request_id="r1", info=info, state=state)


def test_pickle_payload_is_rejected_with_a_clear_error():
    payload = pickle.dumps({"type": "agent_submission", "info": {}})
    with pytest.raises(ProtocolError, match=r"not a valid msgpack payload|a PDO message is a map"):
        decode(payload)


@pytest.mark.parametrize("cut", [1, 5, 17, -1])
def test_truncated_message_is_rejected(cut):
    data = encode(_submission())
    with pytest.raises(ProtocolError):
        decode(data[:cut])


def test_garbled_messages_are_rejected():
    data = bytearray(encode(_submission()))
    rng = np.random.default_rng(0)
    refused = 0
    for _ in range(200):
        corrupt = bytearray(data)
        for i in rng.integers(0, len(corrupt), size=4):
            corrupt[i] = rng.integers(0, 256)
        try:
            decode(bytes(corrupt))
        except ProtocolError:
            refused += 1
        # a corruption may still decode into a *valid* message; it must never raise anything else
    assert refused > 100
    with pytest.raises(ProtocolError, match="empty"):
        decode(b"")
    with pytest.raises(ProtocolError, match="not a PDO frame"):
        decode(msgpack.packb([1, 2, 3]))
    with pytest.raises(ProtocolError, match="unknown message type"):
        decode(frame.write_frame({"type": "evil"}))
    with pytest.raises(ProtocolError, match="extension type"):
        decode(msgpack.packb(msgpack.ExtType(1, b"x")))


def _raw(message):
    """The message's dump as the frame carries it, tensors' data as bytes (to edit and reframe)."""
    def plain(value):
        if isinstance(value, dict):
            return {k: plain(v) for k, v in value.items()}
        return bytes(value) if isinstance(value, memoryview) else value
    return plain(frame.read_frame(encode(message)))


def test_bad_tensors_are_rejected_with_the_reason():
    raw = _raw(_submission())
    cases = {
        "needs 24 bytes": lambda t: t.update(data=t["data"][:-1]),
        "not allowed": lambda t: t.update(dtype="object"),
        "negative": lambda t: t.update(shape=[-3, -2]),
        "NaN or infinite": lambda t: t.update(data=np.full((3, 2), np.nan, np.float32).tobytes()),
    }
    for reason, mutate in cases.items():
        broken = _raw(_submission())
        mutate(broken["state"]["policy.w"])
        with pytest.raises(ProtocolError, match=reason) as refused:
            decode(frame.write_frame(broken))
        assert "state.policy.w" in str(refused.value)  # the refusal names the field
    assert decode(frame.write_frame(raw)) == _submission()


def test_a_bad_tensor_in_a_truncated_frame_is_refused_as_a_protocol_error():
    """The reproduced defect (found by tests/test_fuzz_ports.py): the first tensor's bad dtype sent
    decoding to the plain re-read, whose FrameError for the truncated second tensor escaped."""
    raw = _raw(_submission())
    raw["state"]["policy.w"]["dtype"] = "floa.32"
    raw["state"]["z.last"] = {"dtype": "float32", "shape": [8], "data": np.zeros(8, np.float32).tobytes()}
    truncated = frame.write_frame(raw)[:-4]
    with pytest.raises(ProtocolError, match="out of range"):
        decode(truncated)


def test_size_limits():
    with pytest.raises(ProtocolError, match="exceeds the limit"):
        decode(encode(_submission()), max_bytes=10)
    raw = _raw(_submission())
    raw["state"]["huge"] = {"dtype": "float64", "shape": [2**40], "data": b""}
    with pytest.raises(ProtocolError, match="exceeds the limit of 536870912"):
        decode(frame.write_frame(raw))


def test_each_kind_of_message_has_a_byte_cap():
    """Issue 29, item 3: before, every kind could take up to 1 GiB (a 2 MiB command's reason, a
    65 MiB state sample were decoded and handed to the role)."""
    long = protocol.encode(protocol.Command(action="stop", reason="x" * (2 << 20)))
    with pytest.raises(ProtocolError, match=r"command.*exceeds the limit of 1048576"):
        decode(long, protocol.Command)
    rows = (65 << 20) // 12
    sample = protocol.encode(StateSample(learner=0, env_steps=0,
                                         obs=WireTensor.from_array(np.zeros((rows, 3), np.float32))))
    with pytest.raises(ProtocolError, match=r"state_sample.*exceeds the limit of 67108864"):
        decode(sample, StateSample)
    assert decode(protocol.encode(protocol.Command(action="stop", reason="x" * 1000)), protocol.Command)
    for kind, cap in protocol.MESSAGE_BYTE_CAPS.items():
        assert kind in protocol.message_types() and 0 < cap <= codec.MAX_MESSAGE_BYTES


def test_the_byte_caps_come_from_the_runs_config():
    """Issue 29, item 3: the caps are the config's ``zenoh.message_caps``, set for each process."""
    from pdo.config import RunConfig
    from pdo.wire.process import apply_message_caps

    small = protocol.encode(protocol.Command(action="stop", reason="x" * 3000))
    try:
        apply_message_caps(RunConfig.model_validate({"zenoh": {"message_caps": {"small_mib": 0.002}}}))
        assert protocol.MESSAGE_BYTE_CAPS["command"] == 2097
        with pytest.raises(ProtocolError, match=r"command.*exceeds the limit of 2097"):
            decode(small, protocol.Command)
    finally:
        apply_message_caps(RunConfig())
    assert protocol.MESSAGE_BYTE_CAPS["command"] == 1 << 20 and decode(small, protocol.Command)
    with pytest.raises(ValueError, match="less than or equal to 1024"):
        RunConfig.model_validate({"zenoh": {"message_caps": {"lockstep_mib": 4096}}})


def test_newer_schema_and_wrong_type_are_refused():
    raw = _raw(_submission())
    raw["schema_version"] = protocol.SCHEMA_VERSION + 1
    with pytest.raises(ProtocolError, match="schema_version"):
        decode(frame.write_frame(raw))
    with pytest.raises(ProtocolError, match="expected a state_sample"):
        decode(encode(_submission()), StateSample)
    raw = _raw(_submission())
    raw["unexpected"] = 1
    with pytest.raises(ProtocolError, match="unexpected"):
        decode(frame.write_frame(raw))


def test_state_sample_must_be_two_dimensional():
    with pytest.raises(ValueError, match="obs_dim"):
        StateSample(learner=0, env_steps=0, obs=WireTensor.from_array(np.zeros(3, np.float32)))


def test_messages_with_tensors_have_no_json_form():
    with pytest.raises(TypeError, match="no JSON form"):
        to_json(_submission())


def test_generic_values_round_trip_and_refuse_unknown_types():
    value = {"w": np.arange(4.0), "t": torch.ones(2, dtype=torch.int32), "meta": [1, "x", None, 2.5]}
    back = codec.decode_value(codec.unpack(codec.pack(codec.encode_value(value))))
    np.testing.assert_array_equal(back["w"], np.arange(4.0))
    np.testing.assert_array_equal(back["t"], np.ones(2, np.int32))
    assert back["meta"] == [1, "x", None, 2.5]
    with pytest.raises(TypeError, match="set"):
        codec.encode_value({1, 2})


_plain = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**63), 2**64 - 1) | _finite | st.text(max_size=8)
    | st.binary(max_size=8) | st.sampled_from([b"\x01" * 70_000, b"\x02" * 2**17]),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner, max_size=4),
    max_leaves=30,
)


@settings(max_examples=300, deadline=None)
@given(value=_plain)
def test_pack_is_byte_identical_to_msgpack(value):
    # the spliced encoder is an optimisation only: any msgpack reader sees the same bytes
    assert codec.pack(value) == msgpack.packb(value, use_bin_type=True)


def test_pack_matches_msgpack_for_deep_values_and_bin_size_classes():
    deep = b"\x03" * 70_000
    for _ in range(12):
        deep = {"x": [deep, 1]}
    assert codec.pack(deep) == msgpack.packb(deep, use_bin_type=True)
    for size in (0, 255, 256, 32 * 1024 - 1, 32 * 1024, 65_535, 65_536, 2**20 + 3):
        value = {"data": bytes(size), "tuple": (1, bytearray(size))}
        assert codec.pack(value) == msgpack.packb(value, use_bin_type=True)
        tensors = [{"shape": [size], "data": b"\x07" * size, "dtype": "uint8"},  # tensor parts, any key order
                   {"dtype": "uint8", "shape": [size], "data": "not bytes"}, {"dtype": 1, "shape": 2, "data": 3}]
        assert codec.pack(tensors) == msgpack.packb(tensors, use_bin_type=True)
    with pytest.raises(TypeError):
        codec.pack({"x": object()})


def test_large_states_round_trip_through_the_spliced_encoder():
    rng = np.random.default_rng(3)
    arrays = {"big": rng.standard_normal(2**18).astype(np.float32), "mid": rng.standard_normal((128, 72)),
              "small": np.arange(5, dtype=np.int64), "empty": np.zeros((0, 3), np.float32)}
    message = AgentSubmission(request_id="r", info=EliteInfo(id="r", fitness=1.0), state=protocol.tensor_dict(arrays))
    data = encode(message)
    back = decode(data, AgentSubmission)
    for name, array in arrays.items():
        np.testing.assert_array_equal(back.state[name].to_numpy(), array)
        assert back.state[name].data.obj is data  # read in place: a view of the payload, no copy


def test_tensors_are_checked_once_and_bad_data_still_refused(monkeypatch):
    state = protocol.tensor_dict({"w": np.ones(3, np.float32)})
    checks = []  # the passes over a tensor's bytes (the finiteness check)
    original = codec.tensor_view
    monkeypatch.setattr(codec, "tensor_view",
                        lambda *a, check_finite=True, **k: (checks.append(1) if check_finite else None)
                        or original(*a, check_finite=check_finite, **k))
    info = EliteInfo(id="a", fitness=1.0)
    AgentSubmission(request_id="a", info=info, state=state)
    assert checks == []  # embedding a built tensor does not re-scan its bytes
    decode(encode(AgentSubmission(request_id="a", info=info, state=state)))
    assert checks == [1]  # a received one is checked
    nan = np.array([1.0, np.nan], np.float32).tobytes()
    with pytest.raises(ValueError, match="NaN"):
        AgentSubmission(request_id="a", info=info, state={"w": {"dtype": "float32", "shape": [2], "data": nan}})


def test_key_space():
    keys = RunKeys("exp-1")
    assert keys.archive_submit == "pdo/exp-1/archive/submit"
    assert keys.archive_elite("abc") == "pdo/exp-1/archive/elite/abc"
    assert keys.learner_states(3) == "pdo/exp-1/learner/3/states"
    assert keys.alive("learner", 2) == "pdo/exp-1/alive/learner/2"
    assert RunKeys.parse_alive(keys.alive("diversifier")) == ("diversifier", 0)
    for bad in ("a/b", "*", "x y", ""):
        with pytest.raises(ValueError):
            RunKeys(bad)
    with pytest.raises(ValueError, match="elite id"):
        keys.archive_elite("../x")
    with pytest.raises(ValueError, match="unknown role"):
        keys.alive("oracle")
