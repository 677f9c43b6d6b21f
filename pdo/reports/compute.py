"""What an experiment cost: each method's runs in wall hours and core-hours (issue 26)."""

from __future__ import annotations

import contextlib
import json

from pdo.records.run_dir import ExperimentDir

from .folder import Context
from .tables import markdown_table


def run_cores(ctx: Context) -> dict[str, int]:
    """Run name -> the number of cores the runner pinned its latest attempt to (status.json; older
    runners did not record it)."""
    with contextlib.suppress(OSError, ValueError, TypeError, AttributeError):
        entries = json.loads(ExperimentDir(ctx.out).status.read_text())
        return {name: len(entry["cores"]) for name, entry in entries.items() if entry.get("cores")}
    return {}


def compute_section(ctx: Context) -> str:
    """The finished runs' wall time, the CPU their processes used (summary.json's ``cpu_s``) and the
    cores they held (wall time x the cores they were pinned to), per method and in all."""
    cores = run_cores(ctx)
    head = ["method", "runs", "wall h", "CPU core-h", "held core-h (wall x cores)"]
    rows, totals = [], [0, 0.0, 0.0, 0.0]
    for method in ctx.entries:
        done = [i for i in ctx.infos if i.run.method == method and i.finished and i.summary is not None]
        wall = sum(i.summary.wall_s for i in done) / 3600
        cpu = sum(i.summary.cpu_s for i in done) / 3600
        held_runs = [i for i in done if i.run.name in cores]
        held = sum(i.summary.wall_s * cores[i.run.name] for i in held_runs) / 3600
        rows.append([method, str(len(done)), f"{wall:.2f}",
                     f"{cpu:.2f}" if all(i.summary.cpu_s for i in done) and done else "–",
                     f"{held:.2f}" if done and len(held_runs) == len(done) else "–"])
        totals = [totals[0] + len(done), totals[1] + wall, totals[2] + cpu, totals[3] + held]
    rows.append(["all", str(totals[0]), f"{totals[1]:.2f}", f"{totals[2]:.2f}" if totals[2] else "–",
                 f"{totals[3]:.2f}" if totals[3] else "–"])
    return "\n".join([
        "## Compute", "",
        markdown_table(head, rows, [False] + [True] * 4), "",
        "Finished runs only. CPU core-hours: user + system CPU of each run's coordinator and the local workers it "
        "started (`summary.json`'s `cpu_s`; a resumed run counts its last session; '–' where a run did not record "
        "it). Held core-hours: each run's wall time times the cores the experiment runner pinned it to "
        "(`status.json`); the gap between the two is what the held cores spent idle.", ""])
