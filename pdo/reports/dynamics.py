"""The report's learning dynamics: how each run's population moved, not in the paper.

- the diversity phases' log det before and after each phase (diversifier/phases.csv, by round);
- the diversified agents the archive admitted on merit (phases.csv's ``inserted``);
- the exploitations the learners carried out (learners/*/exploits.csv), and how many took a diversified agent;
- the bandit's lambda per round (rounds.csv; DvD, DSE-UCB, EDO-CS);
- issue 25's diagnostics of the diversity term, from metrics.csv against the slowest learner's env
  steps: det and log det of ``beta K + (1 - beta) I``, the mean pairwise action distance of the M
  policies, and the gradient norms of the diversity term and (bandit methods) of the reward term.
  A run's row holds the lockstep hub's means since the previous row, or PDO's last phase. A det at its
  bound, a flat distance or a diversity norm decades under the reward norm is a term that does nothing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from pdo.archive_service.elite import ORIGINS
from pdo.records.run_dir import RunDir
from pdo.records.runlog import read_rows
from pdo.wire.protocol import DIAGNOSTICS

from .folder import Context, RunInfo, image_link
from .tables import aggregate, band, cumulative, fmt_aggregate, last_per_x, markdown_table, number

STEPS = "min_learner_steps"
#: the diagnostic panels: (title, y label, columns drawn (the first solid, the second dashed), y scale)
DIAGNOSTIC_PANELS = (
    ("det(beta K + (1 - beta) I)", "det", ("det",), "linear"),
    ("log det", "log det", ("logdet",), "linear"),
    ("mean pairwise action distance", "distance", ("action_distance",), "linear"),
    ("gradient norm: diversity (solid), reward (dashed)", "norm", ("diversity_grad_norm", "reward_grad_norm"), "log"),
)


def diagnostic_curves(rows: Sequence[dict]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """metrics.csv rows -> each diagnostic column's curve against min_learner_steps (the last value at
    each step; rows without it left out)."""
    return {name: last_per_x([r.get(STEPS) for r in rows], [r.get(name) for r in rows]) for name in DIAGNOSTICS}


def grad_ratio(rows: Sequence[dict]) -> float:
    """The mean over rows of diversity_grad_norm / reward_grad_norm (rows with both, reward > 0); NaN if none."""
    ratios = [number(r.get("diversity_grad_norm")) / number(r.get("reward_grad_norm")) for r in rows
              if number(r.get("reward_grad_norm")) > 0 and math.isfinite(number(r.get("diversity_grad_norm")))]
    return float(np.mean(ratios)) if ratios else math.nan


def _mean_of(rows: Sequence[dict], name: str) -> float:
    values = [v for v in (number(r.get(name)) for r in rows) if math.isfinite(v)]
    return float(np.mean(values)) if values else math.nan


def _last_of(rows: Sequence[dict], name: str) -> float:
    values = [v for v in (number(r.get(name)) for r in rows) if math.isfinite(v)]
    return values[-1] if values else math.nan


def _phases(info: RunInfo) -> list[dict]:
    return read_rows(RunDir(info.directory).diversifier.phases)


def _exploit_curve(info: RunInfo) -> tuple[np.ndarray, np.ndarray]:
    steps = [number(r.get("env_steps")) for learner in RunDir(info.directory).learner_dirs()
             for r in read_rows(learner.exploits)]
    x, y = cumulative(steps)
    end = max(info.summary.learner_env_steps) if info.summary and info.summary.learner_env_steps else None
    xs, ys = [0.0, *x.tolist()], [0.0, *y.tolist()]
    if end is not None and end > xs[-1]:
        xs.append(float(end))
        ys.append(ys[-1])
    return np.asarray(xs), np.asarray(ys)


def _diversified_exploits(info: RunInfo) -> int:
    """Exploitations that took an agent of a diversity phase: exploits.csv's ``origin``, or in a row without
    one (runs before the column), an elite no learner of the run submitted (the archive holds the learners'
    submissions and the phases' agents only)."""
    learners = RunDir(info.directory).learner_dirs()
    rows = [r for learner in learners for r in read_rows(learner.exploits)]
    submitted = {r.get("id") for learner in learners for r in read_rows(learner.submissions)}
    return sum(r["origin"] == "diversity" if r.get("origin") in ORIGINS else r.get("elite") not in submitted
               for r in rows)


def dynamics_panels(ctx: Context, task: str):
    """The figure's panels and the table's rows for ``task`` (pure of matplotlib: Panel and Line only)."""
    from pdo.config.methods import method_row

    from .figures import Line, Panel

    logdets, exploits, lambdas = [], [], []
    diagnostics: list[list] = [[] for _ in DIAGNOSTIC_PANELS]
    rows = []
    for e in ctx.entries:
        infos = [i for i in ctx.task_infos(task) if i.run.method == e and i.finished]
        if not infos:
            continue
        phase_curves: dict[str, list] = {"before": [], "after": []}
        gains, counts, admitted = [], [], []
        for i in infos:
            phases = _phases(i)
            counts.append(len(phases))
            admitted.append(sum(number(p.get("inserted")) for p in phases) if phases else math.nan)
            for key, curves in phase_curves.items():
                curves.append(last_per_x([p.get("round") for p in phases], [p.get(f"logdet_{key}") for p in phases]))
            gains += [number(p.get("logdet_after")) - number(p.get("logdet_before")) for p in phases]
        for key, curves in phase_curves.items():
            b = band([c for c in curves if len(c[0])])
            if len(b.x):
                logdets.append(Line(f"{ctx.label(e)} {key}", b.x, b.mean, b.std, steps=False, colour_of=e,
                                    dashed=key == "before"))
        b = band([_exploit_curve(i) for i in infos])
        if len(b.x):
            exploits.append(Line(ctx.label(e), b.x, b.mean, b.std, colour_of=e))
        bandit = all(i.config is not None and method_row(i.config.method).lockstep for i in infos)
        if bandit:
            curves = []
            for i in infos:
                r = read_rows(RunDir(i.directory).rounds)
                curves.append(last_per_x([x.get("round") for x in r], [x.get("lambda") for x in r]))
            b = band([c for c in curves if len(c[0])])
            if len(b.x):
                lambdas.append(Line(ctx.label(e), b.x, b.mean, b.std, steps=False, colour_of=e))
        metrics = [read_rows(RunDir(i.directory).metrics) for i in infos]
        per_run = [diagnostic_curves(m) for m in metrics]
        for lines, (_, _, columns, _) in zip(diagnostics, DIAGNOSTIC_PANELS, strict=True):
            for k, name in enumerate(columns):
                b = band([c[name] for c in per_run])
                if len(b.x):
                    label = ctx.label(e) if len(columns) == 1 else f"{ctx.label(e)} {name.split('_')[0]}"
                    lines.append(Line(label, b.x, b.mean, b.std, colour_of=e, dashed=k == 1))
        summaries = [i.summary for i in infos if i.summary is not None]
        rows.append([ctx.label(e), str(len(infos)),
                     fmt_aggregate(aggregate(s.rounds for s in summaries), 1),
                     fmt_aggregate(aggregate(counts), 1),
                     fmt_aggregate(aggregate(gains), 3),
                     fmt_aggregate(aggregate(admitted), 1),
                     fmt_aggregate(aggregate(s.exploitations for s in summaries), 1),
                     fmt_aggregate(aggregate(_diversified_exploits(i) for i in infos), 1),
                     "yes" if bandit else "no",
                     _sci(aggregate(_mean_of(m, "det") for m in metrics)),
                     fmt_aggregate(aggregate(_last_of(m, "action_distance") for m in metrics), 3),
                     _sci(aggregate(grad_ratio(m) for m in metrics))])
    panels = [Panel("log det before (dashed) and after each diversity phase", "round", "log det", logdets,
                    note="no diversity phase"),
              Panel("exploitations carried out", "env steps per learner", "cumulative", exploits,
                    note="no exploitation"),
              Panel("bandit's lambda", "round", "lambda", lambdas, note="no bandit method")]
    panels += [Panel(title, "env steps per learner (slowest learner)", ylabel, lines, yscale=scale,
                     note="no diagnostic in metrics.csv")
               for (title, ylabel, _, scale), lines in zip(DIAGNOSTIC_PANELS, diagnostics, strict=True)]
    return panels, rows


def _sci(agg) -> str:
    """Mean (± std) in 2 significant digits: det and gradient ratios span decades."""
    if agg.n == 0:
        return "–"
    return f"{agg.mean:.2g}" if agg.n == 1 else f"{agg.mean:.2g} ± {agg.std:.2g}"


def dynamics_section(ctx: Context, task: str) -> str:
    from .figures import panels_figure

    panels, rows = dynamics_panels(ctx, task)
    path = panels_figure(panels, ctx.figures / f"dynamics-{task}.png", columns=4,
                         title=f"{task}: learning dynamics (mean ± 1 std over seeds)")
    table = markdown_table(["method", "seeds", "rounds", "diversity phases", "log det gain per phase",
                            "diversified agents admitted", "exploitations", "of a diversified agent", "bandit",
                            "det (run mean)", "action distance (last)", "diversity / reward gradient (run mean)"],
                           rows, [False, True, True, True, True, True, True, True, False, True, True, True])
    return "\n".join([f"## Learning dynamics: {task}", "",
                      "Not in the paper: the diversity phases' log det of the kernel over the M agents before and "
                      "after each phase (diversifier/phases.csv) and how many of the phases' agents the archive "
                      "admitted on merit, the exploitations the learners carried out (learners/*/exploits.csv, "
                      "against the exploited learner's env steps) and how many took a phase's agent (one no "
                      "learner submitted), the bandit's lambda "
                      "per round (rounds.csv; DvD, DSE-UCB, EDO-CS), and the diversity term's diagnostics "
                      "(metrics.csv: PDO's last phase, or the bandit methods' lockstep means since the previous "
                      "row): det and log det of beta K + (1 - beta) I, the mean pairwise action distance of the M "
                      "policies, and the gradient norms of the diversity term (PDO: its phase objective over all M "
                      "policies; bandit methods: lambda det over each actor, mean over learners) and of the "
                      "(1 - lambda) reward term. The ratio column is diversity over reward, bandit methods only; "
                      "under 1/sqrt(minibatch steps per round) the term does nothing (docs/methods/dvd.md, "
                      "\"Gradient ratio\").", "",
                      image_link(ctx, path, "learning dynamics"), "", table, ""])
