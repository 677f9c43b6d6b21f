"""`pdo train` end to end at a tiny budget: files, resume, refusal to overwrite."""

import csv
import math
import subprocess
import sys
from pathlib import Path

import pytest

from pdo.cli.train import CSV_FIELDS, train
from pdo.config.loader import load_config
from pdo.learner.ppo import GRAD_NORMS

SMOKE = Path(__file__).resolve().parents[1] / "configs" / "smoke" / "pdo-pendulum.yaml"
SINGLE = ["method=ppo", "population=1", "diversity.enabled=false", "logging.tensorboard=true"]


def _rows(run_dir):
    with open(run_dir / "metrics.csv") as handle:
        return list(csv.DictReader(handle))


def _scalars(directory):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(directory), size_guidance={"scalars": 0})
    events.Reload()
    return {tag: [(e.step, e.value) for e in events.Scalars(tag)] for tag in events.Tags()["scalars"]}


def test_entry_point_writes_the_run_directory(tmp_path):
    command = [sys.executable, "-m", "pdo.cli", "train", str(SMOKE), "--run-dir", str(tmp_path / "run"),
               *[f"--set={o}" for o in [*SINGLE, "budget.env_steps_per_learner=512"]]]
    result = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    run = tmp_path / "run"
    expected = ("config.yaml", "metrics.csv", "learning_curve.png", "checkpoints/last.safetensors",
                "checkpoints/best.safetensors")
    for name in expected:
        assert (run / name).exists(), name
    assert any((run / "tb").iterdir())
    rows = _rows(run)
    assert [int(r["env_steps"]) for r in rows] == [128, 256, 384, 512]
    assert "512 env steps" in result.stdout
    # every iteration's mean log std and gradient norms of the loss terms, finite, at its env steps
    scalars = _scalars(run / "tb")
    for tag in ("learner/log_std", *(f"learner/{name}" for name in GRAD_NORMS)):
        assert [step for step, _ in scalars.get(tag, [])] == [128, 256, 384, 512], (tag, sorted(scalars))
        assert all(math.isfinite(value) for _, value in scalars[tag]), tag
    # the evaluation rows carry the log std as it was then: Pendulum evaluates every iteration here
    logged = [value for _, value in scalars["learner/log_std"]]
    assert [float(r["log_std"]) for r in rows] == pytest.approx(logged, abs=1e-6)


def test_resume_continues_and_a_second_start_is_refused(tmp_path):
    run = tmp_path / "run"
    first = load_config(SMOKE, [*SINGLE, "budget.env_steps_per_learner=384", "logging.tensorboard=false"])
    assert train(first, run)["env_steps"] == 384
    with pytest.raises(SystemExit, match="--resume"):
        train(first, run)
    longer = load_config(SMOKE, [*SINGLE, "budget.env_steps_per_learner=768", "logging.tensorboard=false"])
    result = train(longer, run, resume=True)
    assert result["env_steps"] == 768
    rows = _rows(run)
    assert [int(r["env_steps"]) for r in rows] == [128, 256, 384, 512, 640, 768]
    assert tuple(rows[0]) == CSV_FIELDS and all(math.isfinite(float(r["log_std"])) for r in rows)
    walls = [float(r["wall_time"]) for r in rows]
    assert walls == sorted(walls)
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3, 4, 5, 6]


def test_a_discrete_policy_leaves_the_log_std_column_empty(tmp_path):
    config = load_config(SMOKE, [*SINGLE, "env.id=CartPole-v1", "env.descriptor=null", "archive.kind=priority",
                                 "budget.env_steps_per_learner=128", "logging.tensorboard=false"])
    train(config, tmp_path / "run")
    rows = _rows(tmp_path / "run")
    assert [r["log_std"] for r in rows] == [""] and rows[0]["eval_return"]
