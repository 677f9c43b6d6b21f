"""Agent files: learner states as safetensors, read back exactly, by us and by the safetensors library;
older .pdoc checkpoints still read; anything else refused with the reason, never unpickled."""

import json
import pickle
import struct
from pathlib import Path

import numpy as np
import pytest
import yaml
from safetensors import safe_open
from safetensors.numpy import save_file

from pdo.agent.safetensors_io import AgentFileError, agent_metadata, load_agent, save_agent
from pdo.config import RunConfig
from pdo.config.loader import config_from_mapping
from pdo.learner.ppo import PPOLearner
from pdo.learner.state import checkpoint_file, learner_state, load_checkpoint, save_checkpoint
from pdo.wire.codec import encode_value, pack


def _config():
    return RunConfig(
        run_id="st-test", method="ppo", population=1,
        env={"id": "Pendulum-v1", "num_envs": 2, "eval_episodes": 1},
        learner={"algo": "ppo", "ppo": {"num_steps": 32, "minibatch_size": 16, "update_epochs": 1,
                                        "hidden_sizes": [8]}},
        budget={"env_steps_per_learner": 1000},
    )


@pytest.fixture(scope="module")
def state():
    """A trained learner's whole state (Adam has stepped: its 0-d float32 step counts exist)."""
    learner = PPOLearner(_config(), seed=0)
    learner.train_iteration()
    out = learner_state(learner) | {"train.wall_time": np.array(12.5)}
    learner.close()
    return out


def test_the_state_holds_every_kind_of_tensor_the_format_must_carry(state):
    kinds = {(a.dtype.name, a.ndim == 0) for a in state.values()}
    assert {("int64", True), ("uint8", False), ("float64", False), ("float64", True), ("float32", False),
            ("float32", True)} <= kinds


def test_a_checkpoint_round_trips_exactly_and_the_safetensors_library_reads_it(state, tmp_path):
    path = tmp_path / "last.safetensors"
    info = {"id": "l0-64", "fitness": -1234.5, "descriptor": [0.25, -0.5], "origin": "reward", "learner": 0,
            "step": 64, "time": 1.5, "cell": None}
    save_checkpoint(state, path, _config(), info)
    back = load_checkpoint(path)
    assert set(back) == set(state)
    for name, array in state.items():
        assert back[name].dtype == array.dtype and back[name].shape == array.shape, name
        np.testing.assert_array_equal(back[name], array, err_msg=name)
        assert back[name].flags.writeable  # a learner copies into its own tensors from these
    # the library, an independent reader: the same tensors and our metadata
    with safe_open(str(path), framework="np") as reader:
        assert set(reader.keys()) == set(state)
        for name in reader.keys():  # noqa: SIM118  (a safe_open handle, not a dict)
            tensor = reader.get_tensor(name)
            assert tensor.dtype == state[name].dtype and tensor.shape == state[name].shape, name
            np.testing.assert_array_equal(tensor, state[name], err_msg=name)
        metadata = reader.metadata()
    assert metadata["format"] == "pdo-agent" and metadata["format_version"] == "1"
    assert metadata["kind"] == "checkpoint" and metadata["run_id"] == "st-test" and metadata["env_id"] == "Pendulum-v1"
    assert json.loads(metadata["fitness"]) == -1234.5 and json.loads(metadata["descriptor"]) == [0.25, -0.5]
    assert metadata["id"] == "l0-64" and json.loads(metadata["cell"]) is None
    assert config_from_mapping(yaml.safe_load(metadata["config"])) == _config()
    assert load_agent(path).info == info
    # and the layout the safetensors spec names, read by hand: u64 header size, JSON, dtype codes, 0-d shapes
    raw = path.read_bytes()
    (size,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8 : 8 + size])
    assert header["counters.env_steps"]["dtype"] == "I64" and header["counters.env_steps"]["shape"] == []
    assert header["rng.numpy"]["dtype"] == "U8" and header["rng.numpy"]["shape"] == [37]
    assert header["obs_norm.mean"]["dtype"] == "F64" and header["policy.trunk.0.weight"]["dtype"] == "F32"
    assert (header["optim.0.step"]["dtype"], header["optim.0.step"]["shape"]) == ("F32", [])
    start, end = header["counters.env_steps"]["data_offsets"]
    assert int(np.frombuffer(raw[8 + size + start : 8 + size + end], "<i8")[0]) == int(state["counters.env_steps"])


def test_a_file_another_tool_wrote_with_our_metadata_loads(state, tmp_path):
    path = tmp_path / "other.safetensors"
    save_file(state, str(path), metadata=agent_metadata("elite", info={"id": "e1", "fitness": 3.0}))
    agent = load_agent(path)
    assert agent.kind == "elite" and agent.info == {"id": "e1", "fitness": 3.0} and agent.config_yaml is None
    for name, array in state.items():
        np.testing.assert_array_equal(agent.state[name], array)
        assert agent.state[name].shape == array.shape


def test_older_pdoc_checkpoints_still_load_and_the_new_file_is_preferred(state, tmp_path):
    (tmp_path / "last.pdoc").write_bytes(pack(encode_value(state)))  # what save_checkpoint wrote before
    assert checkpoint_file(tmp_path / "last.safetensors") == tmp_path / "last.pdoc"
    back = load_checkpoint(tmp_path / "last.pdoc")
    for name, array in state.items():
        assert back[name].dtype == array.dtype and back[name].shape == array.shape
        np.testing.assert_array_equal(back[name], array)
    assert load_agent(tmp_path / "last.pdoc").kind == "legacy"
    save_checkpoint(state, tmp_path / "last.safetensors")
    assert checkpoint_file(tmp_path / "last.safetensors") == tmp_path / "last.safetensors"
    assert checkpoint_file(tmp_path / "best.safetensors") is None


class _Tripwire:
    """Unpickling this creates a file: proof that nothing unpickled it."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self):
        return Path.touch, (self.path,)


def _header_file(header: dict, data: bytes = b"") -> bytes:
    text = json.dumps(header).encode()
    return struct.pack("<Q", len(text)) + text + data


def _bad_files(tmp_path: Path, state: dict) -> dict[str, tuple[bytes, str]]:
    good = tmp_path / "good.safetensors"
    save_agent(good, state, "checkpoint")
    raw = good.read_bytes()
    metadata = agent_metadata("elite")
    return {
        "empty": (b"", "neither safetensors nor an older .pdoc"),
        "text": (b"hello, world\n" * 3, "neither safetensors nor an older .pdoc"),
        "pickle": (pickle.dumps({"state": _Tripwire(tmp_path / "unpickled")}), "neither safetensors nor an older"),
        "truncated": (raw[:-5], "not a valid safetensors file"),
        "foreign safetensors": (_header_file({"w": {"dtype": "F32", "shape": [1], "data_offsets": [0, 4]}},
                                             b"\0" * 4), "not a PDO agent"),
        "newer format": (_header_file({"__metadata__": metadata | {"format_version": "2"}}), "format version '2'"),
        "unknown kind": (_header_file({"__metadata__": metadata | {"kind": "optimizer"}}), "unknown agent kind"),
        "fitness not JSON": (_header_file({"__metadata__": metadata | {"fitness": "high"}}), "is not JSON"),
        "bfloat16": (_header_file({"__metadata__": metadata, "w": {"dtype": "BF16", "shape": [1],
                                                                    "data_offsets": [0, 2]}}, b"\0\0"), "BF16"),
        "msgpack, not tensors": (pack({"a": 1}), "not a learner checkpoint"),
    }


@pytest.mark.parametrize("case", ["empty", "text", "pickle", "truncated", "foreign safetensors", "newer format",
                                  "unknown kind", "fitness not JSON", "bfloat16", "msgpack, not tensors"])
def test_anything_else_is_refused_with_the_reason(state, tmp_path, case):
    data, reason = _bad_files(tmp_path, state)[case]
    path = tmp_path / "bad.safetensors"
    path.write_bytes(data)
    with pytest.raises(AgentFileError, match=r"bad\.safetensors") as refused:
        load_checkpoint(path)
    assert reason in str(refused.value)
    assert not (tmp_path / "unpickled").exists()


def test_a_missing_file_and_a_wrong_name_are_refused(state, tmp_path):
    with pytest.raises(AgentFileError, match="cannot be read"):
        load_agent(tmp_path / "nothing.safetensors")
    with pytest.raises(ValueError, match=r"named \*\.safetensors"):
        save_checkpoint(state, tmp_path / "last.pdoc")
    with pytest.raises(ValueError, match="unknown agent info 'score'"):
        save_agent(tmp_path / "a.safetensors", state, "elite", info={"score": 1})
