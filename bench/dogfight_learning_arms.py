"""Issue 24's ablation of the dogfight learner: `pdo train configs/dogfight/ppo.yaml` with each
change of the final settings switched on in turn, one run per arm and seed, resumable.

    python bench/dogfight_learning_arms.py --out runs/dogfight-arms [--budget 1000000] [--seeds 0]
        [--arms logstd dense wall starts] [--jobs 2]

Each arm is the final config (`configs/dogfight/_base.yaml`) with the later changes switched off:

| arm | log std | entropy | dense terms | expert's wall guard | offensive starts |
| --- | --- | --- | --- | --- | --- |
| logstd | projected, from -0.5 | 0 | off | off | off |
| dense | as above | 0 | on | off | off |
| wall | as above | 0 | on | on | off |
| starts (the final settings) | as above | 0 | on | on | 25% |
| logstd-ent0.05 | projected, from -0.5 | 0.05 (the authors') | off | off | off |
| logstd-ent0.01 | projected, from -0.5 | 0.01 | off | off | off |

"Today's settings" (the clamp at std 1 from log std 0, entropy 0.05, potential shaping only, no wall
guard) cannot be switched on from here, since the clamp is gone: they ran from the commit before
issue 24 (docs/dogfight.md). A run whose metrics reach the budget is skipped; one with a checkpoint
resumes (`pdo train --resume`); `--jobs` runs go side by side, one torch thread each.
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
import time
from pathlib import Path

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "dogfight" / "ppo.yaml"
NO_DENSE = ["env.kwargs.w_attack=0", "env.kwargs.w_defend=0", "env.kwargs.w_boundary=0"]
NO_WALL = ["env.kwargs.expert.wall_guard_m=0"]
NO_STARTS = ["env.kwargs.offensive_start_share=0"]
ARMS: dict[str, list[str]] = {
    "logstd": [*NO_DENSE, *NO_WALL, *NO_STARTS],
    "dense": [*NO_WALL, *NO_STARTS],
    "wall": NO_STARTS,
    "starts": [],
    "logstd-ent0.05": ["learner.ppo.ent_coef=0.05", *NO_DENSE, *NO_WALL, *NO_STARTS],
    "logstd-ent0.01": ["learner.ppo.ent_coef=0.01", *NO_DENSE, *NO_WALL, *NO_STARTS],
}


def finished_steps(run_dir: Path) -> int:
    """The env steps of the last evaluation in the run's metrics.csv (0: none yet)."""
    metrics = run_dir / "metrics.csv"
    if not metrics.exists():
        return 0
    with metrics.open() as f:
        rows = list(csv.DictReader(f))
    return int(rows[-1]["env_steps"]) if rows else 0


def command(arm: str, seed: int, budget: int, run_dir: Path) -> list[str] | None:
    """The `pdo train` call for one run, or None when it is done."""
    if finished_steps(run_dir) >= budget:
        return None
    sets = [*ARMS[arm], f"seed={seed}", f"budget.env_steps_per_learner={budget}", "logging.progress=false"]
    call = [str(Path(sys.executable).with_name("pdo")), "train", str(CONFIG), "--run-dir", str(run_dir)]
    call += [arg for s in sets for arg in ("--set", s)]
    if (run_dir / "checkpoints" / "last.safetensors").exists():
        call.append("--resume")
    return call


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--budget", type=int, default=1_000_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--arms", nargs="+", choices=sorted(ARMS), default=list(ARMS))
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    queue = [(arm, seed) for arm in args.arms for seed in args.seeds]
    running: list[tuple[str, subprocess.Popen]] = []
    while queue or running:
        while queue and len(running) < args.jobs:
            arm, seed = queue.pop(0)
            run_dir = args.out / f"{arm}-seed{seed}"
            call = command(arm, seed, args.budget, run_dir)
            if call is None:
                print(f"{run_dir.name}: done, skipped", flush=True)
                continue
            run_dir.mkdir(parents=True, exist_ok=True)
            log = (run_dir / "train.log").open("a")
            print(f"{run_dir.name}: pdo {' '.join(call[1:])}", flush=True)
            running.append((run_dir.name, subprocess.Popen(call, stdout=log, stderr=subprocess.STDOUT)))
        for name, process in list(running):
            if process.poll() is not None:
                print(f"{name}: exit {process.returncode}", flush=True)
                running.remove((name, process))
        time.sleep(5)


if __name__ == "__main__":
    main()
