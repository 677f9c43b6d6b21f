"""`pdo demo` at a tiny budget: the diversity phase moves the agents apart and the archive stays full."""

import io
import os
import subprocess
import sys

import numpy as np
import torch
from rich.console import Console

from pdo.agent.nets import population_outputs
from pdo.agent.policy import policy_from_state
from pdo.algorithms.diversity import surrogate_logdet
from pdo.cli import demo
from pdo.config.loader import apply_overrides, config_from_mapping
from pdo.diversifier.phase import _kernel


def test_demo_entry_point_runs_a_diversity_phase():
    # `python -m pdo.cli.demo`: the `pdo-demo` alias, which runs `pdo demo`
    command = [sys.executable, "-m", "pdo.cli.demo", "--env", "Pendulum-v1", "--population", "3",
               "--steps", "10", "--set", "diversity.learning_rate=0.01"]
    result = subprocess.run(command, capture_output=True, text=True, timeout=300, env=dict(os.environ, COLUMNS="160"))
    assert result.returncode == 0, result.stdout + result.stderr
    assert "entered on merit" in result.stdout and "3 elites" in result.stdout


def _outputs(config, agents, states, spaces):
    """Policies rebuilt from the agents' state dicts, and their outputs on ``states`` (each agent's own view)."""
    built = [policy_from_state(config, agent, *spaces) for agent in agents]
    obs = torch.as_tensor(np.stack([normalizer(states) for _, normalizer in built]))
    with torch.no_grad():
        return population_outputs([policy for policy, _ in built], obs)


def test_the_demo_diversity_phase_moves_the_agents_apart(monkeypatch):
    """Fails when the phase leaves the agents as they were: the agents the demo gets back from the
    phase (those it evaluates into the archive) must act differently, and be more diverse on one
    fixed set of states than the agents it started from."""
    calls = []
    diversify = demo.diversify

    def spy(config, agents, states, obs_space, action_space, rng):
        originals = [{k: np.array(v, copy=True) for k, v in agent.items()} for agent in agents]
        result = diversify(config, agents, states, obs_space, action_space, rng)
        calls.append((config, originals, states, (obs_space, action_space), result))
        return result

    monkeypatch.setattr(demo, "diversify", spy)
    base = demo.demo_config(3, "Pendulum-v1", 10).model_dump(mode="json")
    config = config_from_mapping(apply_overrides(base, ["diversity.learning_rate=0.01"]), source="test")
    summary = demo.run_demo(config, Console(file=io.StringIO(), width=160))

    assert len(calls) == 1 and summary["logdet_end"] > summary["logdet_start"]
    config, originals, states, spaces, result = calls[0]
    fixed = states[:256]
    before_means, _ = _outputs(config, originals, fixed, spaces)
    after_means, _ = _outputs(config, result.states, fixed, spaces)
    moved = (after_means - before_means).abs().mean(dim=(1, 2))
    assert (moved > 0.1).all(), moved  # every diversified agent acts differently

    def logdet(agents):
        outputs = _outputs(config, agents, fixed, spaces)
        return float(surrogate_logdet(_kernel(config, outputs, discrete=False), config.diversity.beta))

    gain = logdet(result.states) - logdet(originals)
    assert gain > 1.0, gain
