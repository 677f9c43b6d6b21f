"""The table of README.md from the runs' lockstep.csv: the mean pairwise action distance of the M policies
and the weighted gradient ratio lambda |grad det| / ((1 - lambda) |grad L_PPO|), each averaged over the last
20% of the lockstep steps.

    python docs/results/dvd-lambda/summarize.py runs/i25/dvd-hopper-*
"""

import sys
from pathlib import Path

import numpy as np

from pdo.records.runlog import read_rows


def tail_means(run: Path) -> tuple[float, float]:
    rows = read_rows(run / "lockstep.csv")
    tail = rows[int(0.8 * len(rows)):]
    distance = float(np.mean([float(r["action_distance"]) for r in tail]))
    ratios = []
    for r in tail:
        weight, reward, diversity = float(r["weight"]), r["reward_grad_norm"], r["diversity_grad_norm"]
        if reward and diversity and float(reward) > 0:
            ratios.append(float(diversity) / float(reward) if weight > 0 else 0.0)
    return distance, float(np.mean(ratios)) if ratios else float("nan")


for run in sorted(Path(p) for p in sys.argv[1:] if Path(p, "lockstep.csv").exists()):
    distance, ratio = tail_means(run)
    print(f"{run.name}: action distance {distance:.4g}, weighted gradient ratio {ratio:.3g}")
