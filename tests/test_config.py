"""Typed config: every shipped file validates, bad input is refused with the field's name."""

from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pdo.config import RunConfig
from pdo.config.loader import ConfigError, deep_merge, dump_config, load_config, save_config

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
EXPERIMENTS = sorted(
    p for p in CONFIGS.rglob("*") if p.suffix in (".yaml", ".toml") and not p.name.startswith("_")
    and "experiments" not in p.parts  # experiment specs, not run configs: tests/test_experiment.py plans them
    and p.parent.name != "methods"
)


def test_every_paper_experiment_has_a_file():
    names = {str(p.relative_to(CONFIGS)) for p in EXPERIMENTS}
    for task in ("ant", "hopper", "humanoid", "walker2d"):
        for method in ("ppg", "pbt", "pdo", "dvd", "dse-ucb"):
            assert f"mujoco/{task}-{method}.yaml" in names
    for method in ("ppo", "pbt", "pdo", "pdo-priority", "dvd", "dse-ucb", "edo-cs"):
        assert f"dogfight/{method}.yaml" in names


@pytest.mark.parametrize("path", EXPERIMENTS, ids=lambda p: str(p.relative_to(CONFIGS)))
def test_shipped_config_validates_and_round_trips(path, tmp_path):
    config = load_config(path)
    again = load_config(save_config(config, tmp_path / "resolved.yaml"))
    assert again == config


def test_paper_hyperparameters():
    dogfight = load_config(CONFIGS / "dogfight/pdo.yaml")
    assert dogfight.population == 5 and dogfight.learner.algo == "ppo"
    assert dogfight.learner.ppo.hidden_sizes == [128, 128] and dogfight.learner.ppo.activation == "tanh"
    assert dogfight.archive.kind == "grid" and dogfight.archive.dims == [10, 10]
    assert dogfight.budget.env_steps_per_learner == 3_000_000
    # the public code's rhythm: from 6e5 steps (dogfight) / 2e5 (MuJoCo) on, one exploitation and
    # one diversity phase per evaluation round; "after 6e5 steps" is the start, not an interval
    assert dogfight.exploitation.start_steps == 600_000 and dogfight.learner.eval_interval == 25
    assert dogfight.exploitation.interval_steps is None and dogfight.exploitation.every_rounds == 1
    assert dogfight.diversity.every_rounds == 1 and dogfight.diversity_selection == "clustered"
    assert dogfight.diversity.states_per_batch == 256 and dogfight.diversity.beta == 0.99
    assert not dogfight.diversity.include_std
    assert load_config(CONFIGS / "dogfight/pdo-priority.yaml").diversity_selection == "top"
    hopper = load_config(CONFIGS / "mujoco/hopper-pdo.yaml")
    assert hopper.learner.algo == "ppg" and hopper.learner.ppo.hidden_sizes == [64, 64]
    assert hopper.archive.kind == "priority" and hopper.archive.capacity == 10
    assert hopper.diversity.epochs == 5 and hopper.learner.eval_interval == 10
    assert hopper.exploitation.start_steps == 200_000 and hopper.exploitation.interval_steps is None
    assert hopper.diversity_selection == "top"
    # Adam's epsilon: pbrl's torch default on MuJoCo; SB3's 1e-5 for the run compared with SB3 and the dogfight
    assert hopper.learner.ppo.adam_eps == 1e-8
    assert load_config(CONFIGS / "mujoco/hopper-ddes.yaml").learner.ppo.adam_eps == 1e-8
    assert load_config(CONFIGS / "mujoco/hopper-ppo.yaml").learner.ppo.adam_eps == 1e-5
    assert dogfight.learner.ppo.adam_eps == 1e-5
    assert load_config(CONFIGS / "dogfight/dvd.yaml").bandit.algorithm == "thompson"
    ucb = load_config(CONFIGS / "dogfight/dse-ucb.yaml").bandit
    assert ucb.algorithm == "ucb" and ucb.ucb_c == 1.0  # the authors' dse/bandit.py: + sqrt(2 ln n / t)
    assert load_config(CONFIGS / "dogfight/edo-cs.yaml").exploitation.selection == "clustered"


def _write(tmp_path, text, name="c.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("learner: {ppo: {lr: 0.1}}", "learner.ppo.lr"),
        ("population: 0", "population"),
        ("diversity: {beta: 1.0}", "diversity.beta"),
        ("diversity: {kernel: cosine}", "diversity.kernel"),
        ("archive: {kind: grid, dims: [10, 10], ranges: [[0, 1]]}", "archive.grid"),
        ("archive: {kind: grid, dims: [4], ranges: [[1, 0]]}", "ranges[0]"),
        ("archive: {kind: heap}", "archive"),
        ("zenoh: {connect: ['localhost:7447']}", "zenoh.connect"),
        ("run_id: 'a/b'", "run_id"),
        ("method: ppo", "population: 1"),
        ("method: pbt", "diversity.enabled: false"),
        ("env: {num_envs: 1}\nlearner: {ppo: {num_steps: 8, minibatch_size: 64}}", "minibatch_size"),
        ("bandit: {arms: [0.0, 2.0]}", "bandit.arms"),
        ("bandit: {ucb_c: 0}", "bandit.ucb_c"),
        ("surprise: 1", "surprise"),
    ],
)
def test_bad_values_are_rejected_naming_the_field(tmp_path, text, field):
    with pytest.raises(ConfigError) as info:
        load_config(_write(tmp_path, text))
    assert field in str(info.value)
    assert str(tmp_path) in str(info.value)


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.yaml")
    with pytest.raises(ConfigError, match="unknown config format"):
        load_config(_write(tmp_path, "{}", "c.json"))
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(_write(tmp_path, "a: [1, 2"))
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(_write(tmp_path, "a = [1, 2", "c.toml"))
    with pytest.raises(ConfigError, match="top level must be a mapping"):
        load_config(_write(tmp_path, "- 1\n- 2"))


def test_extends_and_overrides(tmp_path):
    _write(tmp_path, "population: 3\nlearner: {ppo: {learning_rate: 0.001, gamma: 0.9}}", "base.yaml")
    child = _write(tmp_path, "extends: base.yaml\nlearner: {ppo: {gamma: 0.95}}")
    overrides = ["seed=7", "diversity.epochs=9", "archive={kind: priority, capacity: 3}"]
    config = load_config(child, overrides=overrides)
    assert config.population == 3 and config.seed == 7 and config.diversity.epochs == 9
    assert config.learner.ppo.learning_rate == 0.001 and config.learner.ppo.gamma == 0.95
    assert config.archive.capacity == 3
    with pytest.raises(ConfigError, match=r"section\.field=value"):
        load_config(child, overrides=["nonsense"])
    loop = _write(tmp_path, "extends: loop.yaml", "loop.yaml")
    with pytest.raises(ConfigError, match="cycle"):
        load_config(loop)


def test_kind_change_replaces_the_map():
    merged = deep_merge({"archive": {"kind": "grid", "dims": [2]}}, {"archive": {"kind": "priority"}})
    assert merged == {"archive": {"kind": "priority"}}
    assert deep_merge({"a": {"x": 1}}, {"a": {"y": 2}}) == {"a": {"x": 1, "y": 2}}


def test_assignment_is_validated():
    config = RunConfig()
    with pytest.raises(ValueError):
        config.population = -1


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31), role=st.sampled_from(["learner", "diversifier", "archive"]),
       index=st.integers(0, 100))
def test_seeds_are_derived_deterministically_and_distinctly(seed, role, index):
    config = RunConfig(seed=seed)
    assert config.seed_for(role, index) == RunConfig(seed=seed).seed_for(role, index)
    assert config.seed_for(role, index) != config.seed_for(role, index + 1)
    assert 0 <= config.seed_for(role, index) < 2**32


def test_dump_is_plain_yaml():
    text = dump_config(RunConfig())
    assert "!!python" not in text and "population: 5" in text
