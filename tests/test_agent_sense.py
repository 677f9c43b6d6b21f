"""An agent's values are checked for sense, not only its layout (pdo/agent/sense.py; issue 29,
item 2). The roles skipping such agents: tests/test_roles_local.py."""

import numpy as np
import pytest

from pdo.agent.normalization import RunningMeanStd
from pdo.agent.schema import AgentSchema
from pdo.agent.sense import check_values
from pdo.config import RunConfig
from pdo.wire.protocol import tensor_dict

SCHEMA = AgentSchema.for_run(RunConfig())


def test_the_example_agent_is_sane_and_loads():
    """The reproduced defect: example() (which bench/archive_load.py submits) had obs_norm.count 0,
    and every diversity phase over such agents raised in the normaliser's load_state_dict."""
    for part in ("full", "policy"):
        state = SCHEMA.example(part)
        SCHEMA.check_state(state, part)
        SCHEMA.check_state(tensor_dict(state), part)  # as it arrives: WireTensors, read in place
        RunningMeanStd(state["obs_norm.mean"].shape).load_state_dict(
            {k: state[f"obs_norm.{k}"] for k in ("mean", "var", "count")})


@pytest.mark.parametrize(("name", "value", "reason"), [
    ("obs_norm.count", 0.0, "a count must be > 0"),
    ("reward_norm.count", -1.0, "a count must be > 0"),
    ("obs_norm.var", -1e-3, "a variance must be >= 0"),
    ("obs_norm.mean", 1e300, r"\+-1e\+30"),
    ("policy.trunk.0.weight", 3e38, "the weight bound"),
    ("value.net.0.bias", -2e4, "the weight bound"),
    ("policy.log_std", 30.0, "the log std range"),
    ("policy.log_std", -50.0, "the log std range"),
    ("optim.lr", 0.0, "a learning rate must be > 0"),
    ("optim.lr", 5.0, "a learning rate must be > 0"),
    ("optim.0.exp_avg_sq", -1.0, "a second moment must be >= 0"),
    ("optim.1.exp_avg", 1e6, "the moment bound"),
    ("optim.0.step", -1.0, r"\[0, 1e\+12\]"),
    ("counters.env_steps", -5, "a counter must be >= 0"),
])
def test_absurd_values_are_refused_with_the_tensor_named(name, value, reason):
    state = SCHEMA.example()
    if name.startswith("optim.") and name != "optim.lr":
        index = int(name.split(".")[1])
        state[name] = np.zeros((() if name.endswith("step") else SCHEMA.parameters[index]), np.float32)
    state[name] = np.full_like(state[name], value)
    with pytest.raises(ValueError, match=rf"tensor '{name}'.*{reason}"):
        SCHEMA.check_state(state)


def test_values_at_the_edges_of_sense_pass():
    state = SCHEMA.example()
    state["policy.log_std"] = np.full_like(state["policy.log_std"], -5.0)
    state["obs_norm.var"] = np.zeros_like(state["obs_norm.var"])  # a constant observation
    state["obs_norm.mean"] = np.full_like(state["obs_norm.mean"], 1e4)  # altitudes in metres
    state["reward_norm.var"] = np.full_like(state["reward_norm.var"], 3e4)
    state["counters.env_steps"] = np.array(10**9, np.int64)
    check_values(state)
    check_values({"rng.torch": np.full(16, 255, np.uint8), "train.wall_time": np.array(-1.0)})  # not checked
