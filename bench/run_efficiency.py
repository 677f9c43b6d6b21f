"""Whole runs in core-seconds: how much of the flight dynamics' rate a dogfight run turns into training.

    python bench/run_efficiency.py [--steps 122880 --eval-interval 10 --start 40960 --arms pdo3 pbt3 ppo1]

Each arm is a real ``pdo run`` (processes mode: coordinator with its router, archive service,
learners, diversifier) of ``configs/dogfight/{pdo,pbt,ppo}.yaml`` at the given budget, on this
machine's cores. While it runs, every process of the run is sampled from ``/proc`` (user + system
CPU, all threads); afterwards the learners' ``progress.csv`` gives their own thread CPU by part
(``pdo/records/cpu_clock.py``).

The figure: training env steps (all learners) per core-second of the run's wall time on all cores,
divided by the bare JSBSim limit per core (paired ``run()`` calls / decimation), measured first in
the same invocation. The breakdown splits the cores' wall time: the learners' env steps, policy
forwards while acting, the rest of the rollout, the update, their evaluations, the rest of their
processes (transport threads, checkpoints, submissions), the diversifier, the coordinator and its
router, the archive, and idle.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from dogfight_speed import bare_paired_rate
from rich.console import Console
from rich.table import Table
from scaling import children, cpu_seconds

ROOT = Path(__file__).resolve().parents[1]
ROLES = {"pdo.learner.worker": "learner", "pdo.diversifier.worker": "diversifier",
         "pdo.archive_service.worker": "archive"}
ARMS = {"pdo3": ("pdo.yaml", 3), "pbt3": ("pbt.yaml", 3), "ppo1": ("ppo.yaml", 1)}
ITERATION_STEPS = 16 * 256  # configs/dogfight: 16 envs x 256 steps a policy iteration
PARTS = ("env", "policy", "rollout rest", "update", "eval", "learner rest", "diversifier", "coordinator", "archive",
         "idle")


def role_of(pid: int) -> str:
    try:
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except (FileNotFoundError, ProcessLookupError):
        return "gone"
    return next((role for module, role in ROLES.items() if module in cmdline), "coordinator")


def descendants(pid: int) -> list[int]:
    found, todo = [], [pid]
    while todo:
        current = todo.pop()
        found.append(current)
        try:
            todo += children(current)
        except OSError:  # it exited while we looked
            continue
    return found


def run_arm(arm: str, steps: int, eval_interval: int, start: int, workdir: Path) -> dict:
    config, population = ARMS[arm]
    run_dir = workdir / arm
    settings = [f"population={population}", f"budget.env_steps_per_learner={steps}",
                f"learner.eval_interval={eval_interval}", f"exploitation.start_steps={start}",
                "logging.progress=false", "logging.tensorboard=false", f"run_id=bench-efficiency-{arm}"]
    command = [sys.executable, "-m", "pdo.cli", "run", str(ROOT / "configs" / "dogfight" / config),
               "--run-dir", str(run_dir), *(arg for s in settings for arg in ("--set", s))]
    cpu: dict[int, tuple[str, float]] = {}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    while process.poll() is None:
        for pid in descendants(process.pid):
            seconds = cpu_seconds(pid)
            if seconds is not None:  # a pid keeps its role: the cmdline is gone once it exits
                cpu[pid] = (cpu[pid][0] if pid in cpu else role_of(pid), seconds)
        time.sleep(0.2)
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if process.returncode != 0:
        raise SystemExit(f"{arm}: pdo run exited {process.returncode}: {process.stderr.read()[-2000:]}")
    by_role: dict[str, float] = {}
    for role, seconds in cpu.values():
        by_role[role] = by_role.get(role, 0.0) + seconds
    learners = [_last_row(path) for path in sorted((run_dir / "learners").glob("*/progress.csv"))]
    summary = json.loads((run_dir / "summary.json").read_text())
    return {"arm": arm, "wall_s": wall, "roles": by_role, "learners": learners, "summary": summary,
            "rusage_s": (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)}


def _last_row(path: Path) -> dict[str, float]:
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    return {k: float(v) for k, v in rows[-1].items() if v not in ("", None) and k != "time"}


def breakdown(result: dict, cores: int) -> dict[str, float]:
    """Core-seconds by part; they add up to wall x cores."""
    learners, roles = result["learners"], result["roles"]
    total = {part: sum(row.get(f"cpu_{part}_s", 0.0) for row in learners)
             for part in ("env", "policy", "rollout", "update", "eval")}
    parts = {"env": total["env"], "policy": total["policy"],
             "rollout rest": total["rollout"] - total["env"] - total["policy"], "update": total["update"],
             "eval": total["eval"],
             "learner rest": roles.get("learner", 0.0) - total["rollout"] - total["update"] - total["eval"],
             "diversifier": roles.get("diversifier", 0.0), "coordinator": roles.get("coordinator", 0.0),
             "archive": roles.get("archive", 0.0)}
    parts["idle"] = result["wall_s"] * cores - sum(parts.values())
    return parts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=122_880, help="env steps per learner")
    parser.add_argument("--eval-interval", type=int, default=10, help="policy iterations per round")
    parser.add_argument("--start", type=int, default=40_960, help="exploitation.start_steps (phases start there)")
    parser.add_argument("--arms", nargs="+", choices=list(ARMS), default=list(ARMS))
    parser.add_argument("--bare-calls", type=int, default=60_000)
    parser.add_argument("--json", type=Path, help="also write the results here")
    args = parser.parse_args()
    if args.steps % (args.eval_interval * ITERATION_STEPS):
        # a learner's last progress row comes before the evaluation it makes at its budget: off a round's
        # end, that evaluation's CPU would count as "learner rest"
        parser.error(f"--steps must be a multiple of a round, {args.eval_interval} x {ITERATION_STEPS} env steps")
    cores = len(os.sched_getaffinity(0))
    limit = max(bare_paired_rate(args.bare_calls) for _ in range(3)) / 6  # the dogfight's decimation
    console = Console()
    console.print(f"bare JSBSim limit: {limit:.0f} env steps/s per core; {cores} cores")
    results = []
    with tempfile.TemporaryDirectory(prefix="pdo-efficiency-") as tmp:
        for arm in args.arms:
            console.print(f"[bold]{arm}[/]: pdo run, {args.steps} steps per learner ...")
            results.append(run_arm(arm, args.steps, args.eval_interval, args.start, Path(tmp)))
            if args.json:  # as each arm ends: a later arm's failure loses nothing measured
                args.json.write_text(json.dumps(results, indent=2, default=str) + "\n")
    table = Table(title=f"Whole dogfight runs, {args.steps} steps per learner, {cores} cores; "
                        f"the limit: {limit:.0f} steps/s per core")
    for column in ("arm", "steps", "wall s", "phases", "steps / core-s", "ratio to limit", "busy ratio",
                   "sampled / rusage"):
        table.add_column(column, justify="right")
    for result in results:
        steps = sum(row["env_steps"] for row in result["learners"])
        parts = breakdown(result, cores)
        core_seconds = result["wall_s"] * cores
        per_core_s = steps / core_seconds
        result |= {"steps": steps, "parts": parts, "limit": limit, "ratio": per_core_s / limit,
                   "busy_ratio": steps / (core_seconds - parts["idle"]) / limit}
        table.add_row(result["arm"], f"{steps:.0f}", f"{result['wall_s']:.0f}",
                      str(result["summary"].get("diversity_phases", "")), f"{per_core_s:.0f}",
                      f"{result['ratio']:.3f}", f"{result['busy_ratio']:.3f}",
                      f"{sum(result['roles'].values()) / max(result['rusage_s'], 1e-9):.2f}")
    console.print(table)
    parts_table = Table(title="Where the core-seconds go (share of wall x cores)")
    parts_table.add_column("part")
    for result in results:
        parts_table.add_column(result["arm"], justify="right")
    for part in PARTS:
        parts_table.add_row(part, *(f"{r['parts'][part] / (r['wall_s'] * cores):.1%}" for r in results))
    console.print(parts_table)
    console.print("ratio: training env steps per core-second of wall time on all cores, over the limit; busy ratio: "
                  "per busy core-second; sampled / rusage: the /proc samples' CPU over the kernel's count for the "
                  "whole run (below 1: CPU after the last sample)")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2, default=str) + "\n")


if __name__ == "__main__":
    main()
