"""What one evaluation of a trained dogfight agent costs: the paper's 10 deterministic episodes,
side by side, timed without the process start-up.

    python bench/evaluation_cost.py [CHECKPOINT ...] [--repeats 2]

Default checkpoint: issue 24's seed-2 learner at 3M steps, whose episodes last the full 3,000
steps. Per checkpoint: its fitness (which must not move when evaluation gets cheaper), the env
steps, the seconds, and the share an evaluation adds to a round of the paper's rhythm (25
iterations of 4,096 steps) at the given training rate per core.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

from pdo.cli.evaluate import evaluate_state, resolve_target

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "docs/results/dogfight-ppo/issue24/final/starts-seed2/last.safetensors"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="*", type=Path, default=[DEFAULT])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--train-rate", type=float, default=650.0,
                        help="training env steps per core-second (docs/results/dogfight-ppo, issue 24's runs)")
    args = parser.parse_args()
    table = Table(title="One evaluation (10 episodes side by side), best of "
                        f"{args.repeats}; a round: 102,400 training steps at {args.train_rate:g} steps/s")
    for column in ("checkpoint", "fitness", "env steps", "seconds", "steps/s", "share of a round"):
        table.add_column(column, justify="right")
    for path in args.checkpoints:
        target = resolve_target(path)
        best, evaluation = float("inf"), None
        for _ in range(args.repeats):
            start = time.perf_counter()
            evaluation = evaluate_state(target.config, target.state)
            best = min(best, time.perf_counter() - start)
        steps = sum(evaluation.lengths)
        round_s = 102_400 / args.train_rate
        table.add_row(path.parent.name, f"{evaluation.fitness:.4f}", str(steps), f"{best:.2f}", f"{steps / best:.0f}",
                      f"{best / (round_s + best):.1%}")
    Console().print(table)


if __name__ == "__main__":
    main()
