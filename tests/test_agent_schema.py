"""The torch-free agent schema (pdo/agent/schema.py) against the real networks and learners: for
every run config under configs/, the names, shapes and dtypes of ``state_dict`` and the order of
``parameters()`` (which the optimiser slots are indexed by)."""

import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from pdo.agent.nets import ValueNet
from pdo.agent.policy import build_policy
from pdo.agent.schema import AgentSchema
from pdo.config.loader import load_config
from pdo.learner.factory import make_learner
from pdo.learner.state import learner_state

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted(p for folder in ("smoke", "dogfight", "mujoco")
                 for p in (ROOT / "configs" / folder).glob("*.yaml"))


def _spaces(config):
    env = gym.make(config.env.id, **config.env.kwargs)
    try:
        return env.observation_space, env.action_space
    finally:
        env.close()


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_the_schema_is_the_networks_layout(path):
    config = load_config(path)
    obs_space, action_space = _spaces(config)
    schema = AgentSchema.build(config, obs_space, action_space)
    ppo = config.learner.ppo
    learner = config.learner  # PPG, plain or under DDES, has the auxiliary value head
    policy = build_policy(config, obs_space, action_space,
                          aux_value=learner.algo == "ppg" or (learner.algo == "ddes" and learner.ddes.base == "ppg"))
    value = ValueNet(int(np.prod(obs_space.shape)), ppo.hidden_sizes, ppo.activation)
    for prefix, module in (("policy", policy), ("value", value)):
        real = {f"{prefix}.{k}": (tuple(t.shape), str(t.dtype).removeprefix("torch."))
                for k, t in module.state_dict().items()}
        ours = {k: v for k, v in schema.exact.items() if k.startswith(prefix + ".")}
        assert ours == real
    assert schema.parameters == tuple(tuple(p.shape) for p in [*policy.parameters(), *value.parameters()])


@pytest.mark.parametrize(("name", "sets"), [("ppo-pendulum", []), ("ppg-pendulum", []),
                                           ("ddes-hopper", ["learner.ddes.base=ppg"]),
                                           ("ppo-pendulum", ["learner.ppo.state_std_range=1.0"]),
                                           ("ppg-pendulum", ["learner.ppo.state_std_range=1.0"])])
def test_a_trained_learners_state_passes_the_schema_exactly(name, sets):
    config = load_config(ROOT / "configs" / "smoke" / f"{name}.yaml", ["budget.env_steps_per_learner=128", *sets])
    learner = make_learner(config, seed=0)
    try:
        learner.train_iteration()  # Adam's slots exist after the first step
        state = learner_state(learner)
    finally:
        learner.close()
    schema = AgentSchema.for_run(config)
    schema.check_state(state)
    assert {k for k in state if k.split(".")[0] in ("policy", "value", "obs_norm", "reward_norm", "counters")} \
        == {k for k in schema.exact if not k.endswith(".lr") and k != "rng.numpy"}
    slots = [k for k in state if k.startswith(schema.optimizers) and not k.endswith(".lr")]
    assert any(k.startswith("policy.std_head.") for k in state) == bool(sets and "state_std" in sets[0])
    if name == "ppo-pendulum":  # PPG: no aux-head slots before its auxiliary phase, an optional part
        assert len(slots) == 3 * len(schema.parameters)
    wrong = dict(state, **{"optim.0.exp_avg": np.zeros((1, 1), np.float32)})
    with pytest.raises(ValueError, match=r"optim\.0\.exp_avg"):
        schema.check_state(wrong)


def test_the_archive_and_the_coordinator_start_without_torch(tmp_path):
    code = ("import sys, pdo.archive_service.worker, pdo.coordinator.run, pdo.cli.app\n"
            "from pdo.agent.schema import AgentSchema\nfrom pdo.config import RunConfig\n"
            "AgentSchema.for_run(RunConfig())\nprint(sorted(m for m in ('torch', 'matplotlib') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "['matplotlib']"  # the figures; torch is what costs 2.5 s of CPU

