"""The cost of synchronisation that PDO avoids: a learner's env steps per second under DvD (the
minibatch lockstep) and under PDO (asynchronous learners and diversifier), M = 2 and M = 4, on
Hopper-v5 with the paper's MuJoCo settings (configs/mujoco/hopper-{pdo,dvd}.yaml), measured in the
same run; and the share of a DvD learner's wall time spent waiting in the lockstep.

    python bench/sync_cost.py [--iterations 6] [--populations 2 4]

Rates come from each learner's progress.csv (one row per policy iteration, so the start-up of the
processes is left out), averaged over the learners; the wait from its ``lockstep_wait_s`` column.
Both methods evaluate (2 episodes every 2 iterations) and exploit alike; DvD has no diversifier,
PDO's runs beside its learners. On a 2-core machine M = 4 means four learners per two cores for
both methods.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from rich.console import Console
from rich.progress import track
from rich.table import Table

import pdo
from pdo.records.runlog import read_rows

ROOT = Path(__file__).resolve().parents[1]


def learner_rates(run_dir: Path, population: int) -> tuple[float, float | None]:
    """Mean env steps per second over the learners, and the mean share of wall time waiting."""
    rates, waits = [], []
    for index in range(population):
        rows = read_rows(run_dir / "learners" / str(index) / "progress.csv")
        first, last = rows[0], rows[-1]
        elapsed = float(last["time"]) - float(first["time"])
        rates.append((int(last["env_steps"]) - int(first["env_steps"])) / elapsed)
        if last["lockstep_wait_s"]:
            waits.append((float(last["lockstep_wait_s"]) - float(first["lockstep_wait_s"])) / elapsed)
    return sum(rates) / len(rates), (sum(waits) / len(waits) if waits else None)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=6, help="policy iterations per learner (2048 steps each)")
    parser.add_argument("--populations", type=int, nargs="+", default=[2, 4])
    parser.add_argument("--port", type=int, default=17611)
    args = parser.parse_args()
    runs = [(m, method) for m in args.populations for method in ("pdo", "dvd")]
    results: dict[tuple[int, str], tuple[float, float | None]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for number, (population, method) in enumerate(track(runs, description="runs")):
            overrides = [f"population={population}", f"budget.env_steps_per_learner={2048 * args.iterations}",
                         "env.eval_episodes=2", "learner.eval_interval=2", "exploitation.start_steps=0",
                         "logging.progress=false", "logging.tensorboard=false", f"run_id=bench-sync-{number}",
                         f"zenoh.listen=[tcp/127.0.0.1:{args.port + number}]"]
            run_dir = Path(tmp) / f"{method}-{population}"
            pdo.run(ROOT / "configs" / "mujoco" / f"hopper-{method}.yaml", mode="processes", overrides=overrides,
                    run_dir=run_dir, console=Console(quiet=True))
            results[population, method] = learner_rates(run_dir, population)
    table = Table(title=f"Synchronisation cost on Hopper-v5, {args.iterations} iterations of 2048 steps per learner")
    for column in ("M", "PDO steps/s per learner", "DvD steps/s per learner", "DvD / PDO", "DvD wait share"):
        table.add_column(column, justify="right")
    for population in args.populations:
        pdo_rate, _ = results[population, "pdo"]
        dvd_rate, wait = results[population, "dvd"]
        table.add_row(str(population), f"{pdo_rate:.0f}", f"{dvd_rate:.0f}", f"{dvd_rate / pdo_rate:.2f}",
                      "-" if wait is None else f"{wait:.1%}")
    Console().print(table)


if __name__ == "__main__":
    main()
