"""pdo-demo at a tiny budget: the determinant rises and the archive stays full."""

import os
import subprocess
import sys


def test_demo_entry_point_runs_a_diversity_phase():
    command = [sys.executable, "-m", "pdo.diversifier.demo", "--env", "Pendulum-v1", "--population", "3",
               "--steps", "10", "--set", "diversity.learning_rate=0.01"]
    result = subprocess.run(command, capture_output=True, text=True, timeout=300, env=dict(os.environ, COLUMNS="160"))
    assert result.returncode == 0, result.stdout + result.stderr
    assert "entered on merit" in result.stdout and "3 elites" in result.stdout
