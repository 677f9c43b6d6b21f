"""What an experiment cost: each method's runs in wall hours and core-hours (issue 26)."""

from __future__ import annotations

from pdo.experiments.status import Progress
from pdo.records.run_dir import ExperimentDir

from .folder import Context
from .tables import markdown_table


def run_status(ctx: Context) -> Progress:
    """The runner's status.json: each run's attempts, and the cores it pinned the latest attempt to
    (older runners did not record them)."""
    return Progress.load(ExperimentDir(ctx.out).status, {i.run.name: i.state for i in ctx.infos})


def compute_section(ctx: Context) -> str:
    """The finished runs' wall time, the CPU their processes used (summary.json's ``cpu_s``) and the
    cores they held (wall time x the cores they were pinned to), per method and in all. A number
    that some run cannot give is '–', in its method's row and in the total."""
    status = run_status(ctx)
    head = ["method", "runs", "wall h", "CPU core-h", "held core-h (wall x cores)"]
    rows, totals = [], {"runs": 0, "wall": 0.0, "cpu": 0.0, "held": 0.0}
    complete = {"cpu": True, "held": True}
    for method in ctx.entries:
        done = [i for i in ctx.infos if i.run.method == method and i.finished and i.summary is not None]
        # cpu_s is the last session's: only a run that ran in one attempt has its whole CPU there
        cpu_known = all(i.summary.cpu_s > 0 and status.attempts.get(i.run.name) == 1 for i in done)
        held_known = all(status.cores.get(i.run.name) for i in done)
        wall = sum(i.summary.wall_s for i in done) / 3600
        cpu = sum(i.summary.cpu_s for i in done) / 3600
        held = sum(i.summary.wall_s * len(status.cores.get(i.run.name, ())) for i in done) / 3600
        rows.append([method, str(len(done)), f"{wall:.2f}", f"{cpu:.2f}" if done and cpu_known else "–",
                     f"{held:.2f}" if done and held_known else "–"])
        totals = {"runs": totals["runs"] + len(done), "wall": totals["wall"] + wall, "cpu": totals["cpu"] + cpu,
                  "held": totals["held"] + held}
        complete = {"cpu": complete["cpu"] and cpu_known, "held": complete["held"] and held_known}
    rows.append(["all", str(totals["runs"]), f"{totals['wall']:.2f}",
                 f"{totals['cpu']:.2f}" if complete["cpu"] and totals["runs"] else "–",
                 f"{totals['held']:.2f}" if complete["held"] and totals["runs"] else "–"])
    return "\n".join([
        "## Compute", "",
        markdown_table(head, rows, [False] + [True] * 4), "",
        "Finished runs only. CPU core-hours: user + system CPU of each run's coordinator and the local workers it "
        "started (`summary.json`'s `cpu_s`), given only where every run of the row ran in one attempt (a resumed "
        "run records its last session's CPU only). Held core-hours: each run's wall time, all sessions, times the "
        "cores the experiment runner pinned its latest attempt to (`status.json`). '–': some run of the row "
        "cannot give the number. Where both are given, their gap is what the held cores spent idle.", ""])
