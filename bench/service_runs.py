"""What the service costs around the algorithm, and how much the two PDO phases overlap.

    python bench/service_runs.py [--steps 30000]

(a) One learner's env steps per second inside the service (coordinator + archive + that learner,
    method pbt so no diversifier competes for the CPU) against the same learner alone
    (``pdo-train``), same config and steps, measured in the same run. Target >= 0.95.
(c) A PDO run (M = 2 learners + the diversifier): the fraction of the diversifier's busy time
    (its phases) that overlaps learner training. Target >= 0.9.
Both on Hopper-v5 with 4 envs x 256 steps per learner iteration.
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
import tempfile
from pathlib import Path

from rich.console import Console
from rich.table import Table

from pdo.records.runlog import read_rows


def _run(command: list[str]) -> None:
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise SystemExit(result.stdout[-2000:] + result.stderr[-2000:])


def _progress_rate(path: Path) -> float:
    rows = read_rows(path)
    first, last = rows[0], rows[-1]
    return (int(last["env_steps"]) - int(first["env_steps"])) / (float(last["time"]) - float(first["time"]))


def _alone_rate(path: Path) -> float:
    with open(path) as handle:
        rows = list(csv.DictReader(handle))
    first, last = rows[0], rows[-1]
    return (int(last["env_steps"]) - int(first["env_steps"])) / (float(last["wall_time"]) - float(first["wall_time"]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=30_000)
    parser.add_argument("--port", type=int, default=17555)
    args = parser.parse_args()
    common = ["run_id=bench-service", "env.id=Hopper-v5", "env.num_envs=4", "env.eval_episodes=3",
              "learner.ppo.num_steps=256", "learner.ppo.minibatch_size=64", "learner.ppo.update_epochs=5",
              "learner.eval_interval=2", f"budget.env_steps_per_learner={args.steps}", "logging.progress=false",
              "logging.tensorboard=false", "archive={kind: priority, capacity: 6}", "exploitation.enabled=false",
              f"zenoh.listen=[tcp/127.0.0.1:{args.port}]"]
    smoke = str(Path(__file__).resolve().parents[1] / "configs/smoke/pdo-pendulum.yaml")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        sets = lambda extra: [f"--set={o}" for o in [*common, *extra]]  # noqa: E731
        _run([sys.executable, "-m", "pdo.cli", "train", smoke, "--run-dir", str(tmp / "alone"),
              *sets(["method=ppo", "population=1", "diversity.enabled=false"])])
        _run([sys.executable, "-m", "pdo.cli", "run", smoke, "--run-dir", str(tmp / "service"),
              *sets(["method=pbt", "population=1", "diversity.enabled=false"])])
        alone = _alone_rate(tmp / "alone" / "metrics.csv")
        inside = _progress_rate(tmp / "service" / "learners" / "0" / "progress.csv")
        _run([sys.executable, "-m", "pdo.cli", "run", smoke, "--run-dir", str(tmp / "pdo"),
              *sets(["method=pdo", "population=2", "diversity.enabled=true", "diversity.include_std=false"])])
        with open(tmp / "pdo" / "diversifier" / "phases.csv") as handle:
            phases = [(float(r["started_at"]), float(r["ended_at"])) for r in csv.DictReader(handle)]
        windows = []
        for index in (0, 1):
            times = [float(row["time"]) for row in read_rows(tmp / "pdo" / "learners" / str(index) / "progress.csv")]
            windows.append((times[0], times[-1]))
        start, end = min(w[0] for w in windows), max(w[1] for w in windows)
        busy = sum(b - a for a, b in phases)
        overlap = sum(max(0.0, min(b, end) - max(a, start)) for a, b in phases)
    table = Table(title=f"The service around the algorithm (Hopper-v5, {args.steps} env steps per learner)")
    for column in ("measure", "value", "ratio", "target"):
        table.add_column(column, justify="right")
    table.add_row("(a) learner alone, env steps/s (baseline)", f"{alone:.0f}", "1.00", "")
    table.add_row("(a) the same learner inside the service, env steps/s", f"{inside:.0f}", f"{inside / alone:.2f}",
                  ">= 0.95")
    table.add_row("(c) diversifier busy time, s (baseline)", f"{busy:.1f}", "1.00", "")
    table.add_row(f"(c) of it overlapping learner training ({len(phases)} phases)", f"{overlap:.1f}",
                  f"{overlap / busy:.2f}", ">= 0.9")
    Console(width=140).print(table)


if __name__ == "__main__":
    main()
