"""``pdo report EXPERIMENT_DIR``: the paper's tables and figures from an experiment folder.

    pdo experiment SPEC --out DIR      # the runs
    pdo report DIR                                           # DIR/report.md, DIR/figures/*.png
    pdo report DIR --no-trajectories                         # dogfight: no episodes flown

What the report holds depends on the spec's ``report``: ``table1`` (the paper's Table I, its
claims checked seed by seed, and the archives on one colour scale), ``curves`` (the MuJoCo
figure: the best agent's return against env steps, mean +-1 std over seeds, a panel per task) or
``ablation`` (final max/min fitness, coverage and QD-score against the entries' values, and the
same metrics' curves over env steps). Every report has a header (each run's state, env steps,
wall time, config hash, package versions; the command that reproduces it), the learning dynamics
(log det before and after each diversity phase, exploitations, the bandit's lambda, and the diversity
term's det, log det, action distance and gradient norms: report_dynamics) and, for the
dogfight, four agents from distant archive cells flown for one episode each (a 3-D picture and a
Tacview file each, in DIR/trajectories/). Unfinished or missing runs are listed and left out.
Beside each table of final values go rliable's statistics (Agarwal et al. 2021): the IQM with a
95% stratified-bootstrap CI per metric and method, a figure of performance profiles per task, and
each claim's P(subject > other) beside its seed count.
The numbers come from pdo.reports.tables and report_stats (pure), the pictures from
report_figures.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import yaml

from pdo.experiments.spec import run_dir
from pdo.records.files import shown_path
from pdo.records.run_dir import ExperimentDir, RunDir
from pdo.records.runlog import read_rows

from .archives import archive_seed, archives_section, trajectories_section
from .compute import compute_section
from .dynamics import dynamics_section
from .folder import Context, RunInfo, image_link, read_experiment
from .paper_results import (
    ABLATION_CLAIMS,
    CURVES_CLAIMS,
    DOGFIGHT_TABLE1,
    PAPER_TABLES,
    PaperTable,
)
from .stats import (
    REPS,
    SEED,
    column,
    fmt_estimate,
    improvement,
    improvement_sentence,
    iqm,
    performance_profile,
)
from .tables import (
    TABLE1_METRICS,
    aggregate,
    band,
    by_seed,
    check_claims,
    check_trend,
    claim_sentences,
    digits,
    fmt,
    fmt_aggregate,
    last_per_x,
    markdown_table,
    metric_label,
    number,
    paper_key_of,
    reproducible_spec,
    table1,
    trend_sentence,
)

DOGFIGHT_ID = "pdo/Dogfight-v0"
ABLATION_METRICS = ("max_fitness", "min_fitness", "num_elites", "qd_score")
STATE_WORDS = {"done": "finished", "partial": "unfinished", "pending": "not started"}
DEFINITIONS = """\
- Mean ± std over seeds: the mean and the sample standard deviation (ddof = 1) of the finished runs;
  one seed shows its value alone. Unfinished runs are left out of every number and figure.
- Coverage (elites) is the number of agents in the archive, as the paper's Table I counts it
  ("Coverage refers to the total number of agents in the archive"); coverage (fraction) divides it
  by the grid's cells (or the priority queue's capacity).
- The paper's footnote: "QD-score refers to the total sum of rewards offset by minimum rewards across
  all agents in the archive". Two readings, both reported: QD-score (fixed offset) is the sum over
  elites of fitness minus the run's `archive.qd_offset`, an offset fixed in advance (the dogfight's:
  its lowest possible return, -2001); QD-score (archive-min offset) is the sum over elites of fitness
  minus the archive's own lowest fitness, an offset taken from the data (so it moves with the worst
  elite). The paper's number is printed beside the fixed offset (our reading before issue 25); the
  paper does not say which it used. QD-score (raw) is the plain sum of fitnesses.
- A claim "A above B" is checked seed by seed, the seeds paired by number, on the seeds where both
  finished; a tie is not "above".
- rliable (Agarwal et al. 2021, "Deep RL at the Edge of the Statistical Precipice"), one task at a time
  (a seeds x 1 score matrix per metric and method: the tasks share no scale to normalise by). IQM: the
  interquartile mean, the mean of the middle 50% of the finished seeds' values (25% cut at each end,
  rounded down: the plain mean below four seeds). Its 95% CI: the percentile stratified bootstrap over
  seeds, numpy's global generator seeded for each estimate (`pdo report --reps` resamples). P(A > B),
  the probability of improvement: the chance that a run of A scores above a run of B, over every pair
  of their runs (Mann-Whitney U / (n_A n_B), a tie counting one half; not paired by seed number), its
  CI resampling A's and B's runs independently. A performance profile: the fraction of a method's runs
  above each threshold tau, with its 95% bootstrap band. One seed shows its value alone.
- Best-so-far return (curves): at x env steps per learner, the highest fitness of any learner's
  evaluation at x or fewer of its own env steps (learners/*/submissions.csv); the diversity phase's
  agents are not counted. Curves over env steps are step functions (a value holds until the next
  point, no linear interpolation), averaged on the union of the seeds' points between the latest
  first point and the earliest last point, so every seed has a value at every point."""


def header(ctx: Context, command: list[str]) -> str:
    spec = ctx.plan.spec
    done = sum(i.finished for i in ctx.infos)
    lines = [f"# Experiment {spec.name}", ""]
    if spec.description:
        lines += [spec.description.strip(), ""]
    lines += [f"Report: **{spec.report}**" + (f", paper: `{spec.paper}`" if spec.paper else "")
              + f"; {len(spec.tasks)} task(s), {len(spec.methods)} method(s), seeds {', '.join(map(str, spec.seeds))}, "
              f"mode {spec.mode}; {done} of {len(ctx.infos)} runs finished.", ""]
    lines += ["Reproduce:", "", "```bash", *command, "```", ""]
    return "\n".join(lines)


def reproduce_commands(ctx: Context) -> list[str]:
    """The commands that rerun the experiment and this report; writes DIR/reproduce.yaml."""
    spec = reproducible_spec(ctx.plan.spec.model_dump(mode="json"),
                             [{"task": r.task, "method": r.method, "config": r.config} for r in ctx.plan.runs],
                             base=ctx.out)
    out = shlex.quote(shown_path(ctx.out))  # from where the user stands, as every path in the report
    lines = []
    if spec is not None:
        path = ExperimentDir(ctx.out).reproduce
        path.write_text("# the experiment's spec as plan.json holds it, configs relative to this file (pdo report)\n"
                        + yaml.safe_dump(spec, sort_keys=False))
        lines += [f"pdo experiment {shlex.quote(shown_path(path))} --out {out}"
                  "   # finished runs are kept; --out NEW_DIR runs all again"]
    else:
        lines += ["# one run at a time (plan.json's configs and overrides):"]
        for run in ctx.plan.runs:
            sets = " ".join(f"--set {shlex.quote(s)}" for s in run.overrides)
            lines.append(f"pdo run {shlex.quote(shown_path(run.config))} --mode {ctx.plan.spec.mode} {sets} "
                         f"--run-dir {shlex.quote(shown_path(run_dir(ctx.out, run)))}")
    lines.append(f"pdo report {out}")
    return lines


def runs_section(ctx: Context) -> str:
    ablation = ctx.plan.spec.report == "ablation"
    head = ["run", "task", "method", "seed", *(["value"] if ablation else []), "state", "env steps (all learners)",
            "learner steps / budget", "wall s", "config hash"]
    rows = []
    for i in ctx.infos:
        s = i.summary
        budget = i.config.budget.env_steps_per_learner if i.config is not None else None
        steps = f"{min(s.learner_env_steps)} / {budget}" if s is not None and s.learner_env_steps else "–"
        rows.append([i.run.name, i.run.task, i.run.method, str(i.run.seed), *([f"{i.run.value:g}"] if ablation else []),
                     STATE_WORDS.get(i.state, i.state), str(s.env_steps) if s else "–", steps,
                     fmt(s.wall_s, 1) if s else "–", f"`{s.config_hash[:12]}`" if s and s.config_hash else "–"])
    lines = ["## Runs", "", markdown_table(head, rows, [False] * (5 if ablation else 4) + [False] + [True] * 3
                                           + [False]), ""]
    missing = [i.run.name for i in ctx.infos if not i.finished]
    if missing:
        lines += [f"Left out of every number and figure (not finished): {', '.join(missing)}.", ""]
    summaries = [i for i in ctx.infos if i.summary is not None]
    versions = _by_value(summaries, lambda s: tuple(sorted(s.versions.items())) if s.versions else None)
    for key, who in versions:
        lines.append(f"Versions ({who}): " + ", ".join(f"{k} {v}" for k, v in key) + ".")
    revisions = _by_value(summaries, lambda s: s.source_revision or "not recorded")
    for revision, who in revisions:
        lines.append(f"Source ({who}): `{revision}`.")
    if versions or revisions:
        lines.append("")
    return "\n".join(lines)


def _by_value(infos: list, value) -> list[tuple]:
    """(value, who) for each distinct ``value(summary)`` (None: left out); who is "every run with a
    summary" when all share one, else the runs' names."""
    groups: dict = {}
    for i in infos:
        key = value(i.summary)
        if key is not None:
            groups.setdefault(key, []).append(i.run.name)
    return [(key, "every run with a summary" if len(groups) == 1 else ", ".join(names))
            for key, names in groups.items()]


def _paper_table(ctx: Context, task: str) -> PaperTable | None:
    spec = ctx.plan.spec
    if spec.paper:
        table = PAPER_TABLES.get(spec.paper)
        if table is None:
            ctx.notes.append(f"the spec's paper key {spec.paper!r} is not in pdo.reports.paper_results "
                             f"(known: {', '.join(PAPER_TABLES)})")
        return table
    return DOGFIGHT_TABLE1 if spec.report == "table1" and ctx.env_id(task) == DOGFIGHT_ID else None


def _claims_block(ctx: Context, checks, where: str) -> list[str]:
    """Each claim's seed-by-seed check, each compared pair with rliable's P(subject > other) beside it."""
    results = ctx.results
    lines = []
    for check in checks:
        def beside(pair, check=check):
            scores = [column(by_seed(results, check.task, e, check.claim.metric).values())
                      for e in (check.subject, pair.other)]
            return improvement_sentence(check.subject, pair.other, improvement(*scores, reps=ctx.reps))

        lines.append(f"- *\"{check.claim.text}\"* ({where}):")
        lines += [f"  - {sentence}" for sentence in claim_sentences(check, beside)]
    return lines


def rliable_block(ctx: Context, task: str, metrics: tuple[str, ...], heading: str) -> list[str]:
    """rliable's IQM with its 95% CI per metric and method, and the performance profiles' figure."""
    from .figures import ProfilePanel, profiles_figure

    results = ctx.results
    scores = {e: {m: column(by_seed(results, task, e, m).values()) for m in metrics} for e in ctx.entries}
    rows = [[metric_label(m), *(fmt_estimate(iqm(scores[e][m], reps=ctx.reps), digits(m)) for e in ctx.entries)]
            for m in metrics]
    rows.append(["seeds", *(str(len(scores[e][metrics[0]])) for e in ctx.entries)])
    panels = []
    for m in metrics:
        profile = performance_profile({ctx.label(e): scores[e][m] for e in ctx.entries}, reps=ctx.reps)
        panels.append(ProfilePanel(metric_label(m), profile.taus, profile.curves, profile.low, profile.high))
    path = profiles_figure(panels, ctx.figures / f"profiles-{task}.png",
                           title=f"{task}: performance profiles (fraction of runs above tau, 95% CI)")
    return [f"{heading} Robust statistics (rliable): {task}", "",
            f"IQM (interquartile mean) over the finished seeds with its 95% stratified-bootstrap CI ({ctx.reps} "
            f"resamples, seed {SEED}); with fewer than four seeds the IQM is the mean. Definitions below.", "",
            markdown_table(["metric: IQM [95% CI]", *(ctx.label(e) for e in ctx.entries)], rows), "",
            "Performance profiles: per metric, the fraction of each method's runs above each threshold tau, "
            "with 95% bootstrap bands.", "", image_link(ctx, path, f"performance profiles, {task}"), ""]


def table1_section(ctx: Context, task: str) -> str:
    table = _paper_table(ctx, task)
    canonical = ctx.canonical()
    planned = {e: sum(1 for r in ctx.plan.runs if r.task == task and r.method == e) for e in ctx.entries}
    keys = {e: paper_key_of(e, canonical.get(e), table) for e in ctx.entries}
    lines = [f"## Table I: {task}", ""]
    if table is not None:
        lines += [f"Ours: mean ± std over the finished seeds. Paper: {table.caption}; {table.setting}.", ""]
    lines += [table1(ctx.results, task, ctx.entries, planned, table, keys), ""]
    offsets = {e: {number(i.result().stats.get("qd_offset")) for i in ctx.task_infos(task) if i.run.method == e
                   and i.finished} for e in ctx.entries}
    offsets_text = "; ".join(f"{e} {', '.join(fmt(o, 1) for o in sorted(v))}" for e, v in offsets.items() if v)
    if offsets_text:
        lines += [f"QD offsets (archive.qd_offset): {offsets_text}.", ""]
    unmapped = [e for e in ctx.entries if table is not None and keys[e] is None]
    if unmapped:
        lines += [f"No column in the paper's table for: {', '.join(unmapped)}.", ""]
    checks = check_claims(DOGFIGHT_TABLE1.claims, ctx.results, task, ctx.entries, canonical, ctx.values, table)
    where = ("Table I's text" if ctx.env_id(task) == DOGFIGHT_ID
             else f"Table I's text, a claim about the dogfight checked here on {task}")
    lines += rliable_block(ctx, task, TABLE1_METRICS, "###")
    lines += ["### The paper's claims, checked", "", *_claims_block(ctx, checks, where), ""]
    return "\n".join(lines)


def _final_table(ctx: Context, task: str, metrics: tuple[str, ...]) -> str:
    head = ["method", "seeds", *(metric_label(m) for m in metrics)]
    rows = []
    for e in ctx.entries:
        row = [ctx.label(e)]
        seeds = by_seed(ctx.results, task, e, metrics[0])
        row.append(str(len(seeds)))
        row += [fmt_aggregate(aggregate(by_seed(ctx.results, task, e, m).values()), digits(m)) for m in metrics]
        rows.append(row)
    return markdown_table(head, rows, [False, True, *([True] * len(metrics))])


def curves_section(ctx: Context) -> str:
    from .figures import Line, Panel, panels_figure

    panels = []
    for task in ctx.plan.spec.tasks:
        lines = []
        for e in ctx.entries:
            curves = [i.curve for i in ctx.task_infos(task) if i.run.method == e and i.finished]
            b = band(curves)
            if len(b.x):
                lines.append(Line(f"{ctx.label(e)} (n={b.n})", b.x, b.mean, b.std))
        panels.append(Panel(task, "env steps per learner", "best return so far", lines, note="no finished run"))
    path = panels_figure(panels, ctx.figures / "curves.png", columns=4,
                         title="best agent's return (mean ± 1 std over seeds)")
    out = ["## The MuJoCo figure: the best agent's return against env steps", "",
           image_link(ctx, path, "best return curves"), "",
           "Best return so far over the population (definition below), mean ± 1 std over the finished seeds.", ""]
    canonical = ctx.canonical()
    for task in ctx.plan.spec.tasks:
        metrics = ("final_best", "max_fitness", "num_elites", "qd_score")
        out += [f"### {task}", "", _final_table(ctx, task, metrics), "", *rliable_block(ctx, task, metrics, "####")]
        checks = check_claims(CURVES_CLAIMS, ctx.results, task, ctx.entries, canonical)
        if checks:
            out += ["The paper's claims, checked on the final best return:", "",
                    *_claims_block(ctx, checks, "the MuJoCo figure's text"), ""]
    return "\n".join(out)


def _metric_curve(info: RunInfo, metric: str) -> tuple[np.ndarray, np.ndarray]:
    rows = read_rows(RunDir(info.directory).metrics)
    return last_per_x([r.get("min_learner_steps") for r in rows], [r.get(metric) for r in rows])


def ablation_variants(entries: Sequence[str], values: Mapping[str, float]) -> tuple[list[str], list[str]]:
    """The entries in value order split in two: the first the spec lists at each value (the ablation's
    series and its slopes), and the variants that share a value with it (another objective at the same
    epochs, say), drawn and tabled beside the series but left out of its slopes."""
    primary, variants, seen = [], [], set()
    for entry in sorted(entries, key=lambda e: values[e]):  # stable: the spec's order within a value
        (variants if values[entry] in seen else primary).append(entry)
        seen.add(values[entry])
    return primary, variants


def ablation_section(ctx: Context) -> str:
    from .figures import Line, Panel, panels_figure

    axis = ctx.plan.spec.ablation or "value"
    out = [f"## The ablation: against {axis}", ""]
    primary, variants = ablation_variants(ctx.entries, ctx.values)

    def label(entry: str) -> str:
        return f"{axis} {ctx.values[entry]:g}" if entry in primary else f"{entry} ({ctx.values[entry]:g})"

    for task in ctx.plan.spec.tasks:
        finals, overtime = [], []
        for metric in ABLATION_METRICS:
            series = {e: aggregate(by_seed(ctx.results, task, e, metric).values()) for e in primary + variants}
            shown = [e for e in primary if series[e].n]
            lines = ([Line("mean ± std over seeds", [ctx.values[e] for e in shown], [series[e].mean for e in shown],
                           [series[e].std for e in shown], steps=False)] if shown else [])
            lines += [Line(e, [ctx.values[e]], [series[e].mean], [series[e].std], steps=False)
                      for e in variants if series[e].n]
            finals.append(Panel(f"final {metric_label(metric)}", axis, metric_label(metric), lines,
                                note="no finished run"))
            lines = []
            for e in primary + variants:
                b = band([_metric_curve(i, metric) for i in ctx.task_infos(task) if i.run.method == e and i.finished])
                if len(b.x):
                    lines.append(Line(label(e), b.x, b.mean, b.std, dashed=e in variants))
            overtime.append(Panel(metric_label(metric), "env steps per learner (slowest learner)",
                                  metric_label(metric), lines, note="no finished run"))
        final = panels_figure(finals, ctx.figures / f"ablation-final-{task}.png", title=f"{task}: final archive")
        curves = panels_figure(overtime, ctx.figures / f"ablation-curves-{task}.png",
                               title=f"{task}: archive metrics over env steps (mean ± 1 std over seeds)")
        ordered = sorted(ctx.entries, key=lambda e: ctx.values[e])
        out += [f"### {task}", "", image_link(ctx, final, "final metrics against the ablation value"), "",
                "The paper's version, the four metrics over env steps for each value (metrics.csv against "
                "min_learner_steps):", "", image_link(ctx, curves, "metric curves per ablation value"), "",
                _final_table(ctx, task, ABLATION_METRICS), "", *rliable_block(ctx, task, ABLATION_METRICS, "####")]
        checks = check_claims(ABLATION_CLAIMS, ctx.results, task, ordered, ctx.canonical(), ctx.values)
        out += ["The paper's claims, checked (with diversity: value > 0; without: value 0):", "",
                *_claims_block(ctx, checks, "the ablation's text")]
        for claim in ABLATION_CLAIMS:
            if claim.kind == "trend":
                out += [f"- *\"{claim.text}\"* (the ablation's text):",
                        f"  - {trend_sentence(check_trend(claim, ctx.results, task, primary, ctx.values), axis)}"]
                if variants:
                    out.append(f"  - the slope is over {', '.join(primary)}; {', '.join(variants)} share a value "
                               "with one of them and are compared in the table instead")
        out.append("")
    return "\n".join(out)


# ---------------------------------------------------------------------- the command


def write_report(experiment_dir: Path, trajectories: bool = True, seed: int | None = None,
                 trajectory_method: str | None = None, cells: int = 4, reps: int = REPS) -> Path:
    """Read the folder, write DIR/report.md and its figures; returns the report's path."""
    experiment_dir = Path(experiment_dir)
    the_plan, infos = read_experiment(experiment_dir)
    figures = ExperimentDir(experiment_dir).figures
    figures.mkdir(exist_ok=True)
    ctx = Context(the_plan, infos, experiment_dir, figures, reps=reps)
    if trajectory_method is not None and trajectory_method not in ctx.entries:
        raise SystemExit(f"pdo report: no method {trajectory_method!r} in this experiment ({', '.join(ctx.entries)})")
    parts = [header(ctx, reproduce_commands(ctx)), runs_section(ctx)]
    kind = the_plan.spec.report
    if kind == "curves":
        parts.append(curves_section(ctx))
    elif kind == "ablation":
        parts.append(ablation_section(ctx))
    for task in the_plan.spec.tasks:
        if kind == "table1":
            parts.append(table1_section(ctx, task))
        chosen = archive_seed(ctx, task, seed)
        parts.append(archives_section(ctx, task, chosen))
        if ctx.env_id(task) == DOGFIGHT_ID:
            if trajectories:
                parts.append(trajectories_section(ctx, task, chosen, trajectory_method, cells))
            else:
                parts.append(f"## Trajectories: {task}\n\nNot flown (--no-trajectories).\n")
        parts.append(dynamics_section(ctx, task))
    parts.append(compute_section(ctx))
    parts.append("## Definitions\n\n" + DEFINITIONS + "\n")
    if ctx.notes:
        parts.append("## Notes\n\n" + "\n".join(f"- {n}" for n in ctx.notes) + "\n")
    path = ExperimentDir(experiment_dir).report
    path.write_text("\n".join(parts))
    return path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``pdo report``."""
    parser.epilog = "\n".join(__doc__.splitlines()[2:6])
    parser.add_argument("experiment", type=Path, metavar="EXPERIMENT_DIR",
                        help="an experiment folder (pdo experiment SPEC --out DIR)")
    parser.add_argument("--no-trajectories", dest="trajectories", action="store_false",
                        help="the dogfight: do not fly the four agents (their pictures and Tacview files)")
    parser.add_argument("--seed", type=int, help="the seed whose archives are drawn and flown (default: the "
                        "smallest seed every method finished)")
    parser.add_argument("--trajectory-method", metavar="NAME", help="whose archive's agents are flown (default: "
                        "pdo, else the first method)")
    parser.add_argument("--cells", type=int, default=4, metavar="K", help="agents flown (default: 4)")
    parser.add_argument("--reps", type=int, default=REPS, metavar="N", help="bootstrap resamples of rliable's "
                        f"confidence intervals (default: {REPS}; seeded: the same N gives the same report)")


def command(args: argparse.Namespace) -> int:
    """``pdo report``: write the report, print its path."""
    if args.cells < 1:
        raise SystemExit("pdo report: --cells must be at least 1")
    if args.reps < 1:
        raise SystemExit("pdo report: --reps must be at least 1")
    try:
        path = write_report(args.experiment, args.trajectories, args.seed, args.trajectory_method, args.cells,
                            args.reps)
    except FileNotFoundError as exc:
        raise SystemExit(f"pdo report: {exc}") from None
    text = path.read_text()
    folder = ExperimentDir(path.parent).figures
    figures = sorted(folder.glob("*.png"))
    print(f"{path} ({len(text.splitlines())} lines, {len(figures)} figures in {folder})")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m pdo.reports.report DIR``: ``pdo report`` without the app."""
    parser = argparse.ArgumentParser(prog="pdo report", description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(parser)
    return command(parser.parse_args(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":
    raise SystemExit(main())
