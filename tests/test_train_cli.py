"""`pdo train` end to end at a tiny budget: files, resume, refusal to overwrite."""

import csv
import subprocess
import sys
from pathlib import Path

import pytest

from pdo.config_loader import load_config
from pdo.learner.train import train

SMOKE = Path(__file__).resolve().parents[1] / "configs" / "smoke" / "pdo-pendulum.yaml"
SINGLE = ["method=ppo", "population=1", "diversity.enabled=false", "logging.tensorboard=true"]


def _rows(run_dir):
    with open(run_dir / "metrics.csv") as handle:
        return list(csv.DictReader(handle))


def test_entry_point_writes_the_run_directory(tmp_path):
    command = [sys.executable, "-m", "pdo.coordinator.cli", "train", str(SMOKE), "--run-dir", str(tmp_path / "run"),
               *[f"--set={o}" for o in [*SINGLE, "budget.env_steps_per_learner=512"]]]
    result = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    run = tmp_path / "run"
    expected = ("config.yaml", "metrics.csv", "learning_curve.png", "checkpoints/last.safetensors",
                "checkpoints/best.safetensors")
    for name in expected:
        assert (run / name).exists(), name
    assert any((run / "tb").iterdir())
    assert [int(r["env_steps"]) for r in _rows(run)] == [128, 256, 384, 512]
    assert "512 env steps" in result.stdout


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
    walls = [float(r["wall_time"]) for r in rows]
    assert walls == sorted(walls)
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3, 4, 5, 6]
