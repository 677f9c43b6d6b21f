"""The math of ``pdo report``, pure: numbers in, numbers and markdown out (no files, no matplotlib).

- **Over seeds**: mean and the *sample* standard deviation (ddof = 1; undefined for one seed) of the
  finished runs of a method; unfinished runs are left out and counted.
- **Claims**: a paper's "A is above B" is checked per seed, the seeds paired by number (seed 3 of A
  against seed 3 of B, only seeds where both finished); ties do not count as above.
- **Best-so-far curve** of a run: at ``x`` env steps per learner, the highest fitness any learner's
  evaluation at ``x`` or fewer of its own env steps reached (learners/*/submissions.csv). A
  non-decreasing step function; the diversity phase's agents are not in it (they are not a learner's).
- **Alignment across seeds**: each seed's curve is a step function (its last value held until its
  next point, no linear interpolation), read on the union of the seeds' points between the latest
  first point and the earliest last point, so that every seed has a value at every grid point.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pdo.records.files import shown_path

from .paper_results import WITH_DIVERSITY, WITHOUT_DIVERSITY, Claim, PaperTable, method_label

NAN = float("nan")

#: metric name (summary stats) -> its label in tables and sentences
METRIC_LABELS = {
    "max_fitness": "max fitness", "min_fitness": "min fitness", "mean_fitness": "mean fitness",
    "qd_score": "QD-score (fixed offset)", "qd_score_min": "QD-score (archive-min offset)",
    "qd_score_raw": "QD-score (raw)", "num_elites": "coverage (elites)",
    "coverage": "coverage (fraction)", "final_best": "final best return",
}
TABLE1_METRICS = ("max_fitness", "qd_score", "qd_score_min", "qd_score_raw", "num_elites", "coverage")


def metric_label(metric: str) -> str:
    return METRIC_LABELS.get(metric, metric.replace("_", " "))


def number(value) -> float:
    """A CSV or JSON cell as a float; NaN for an empty, missing or unreadable one."""
    if value is None or value == "":
        return NAN
    try:
        return float(value)
    except (TypeError, ValueError):
        return NAN


# ---------------------------------------------------------------------- runs and seeds


@dataclass(frozen=True)
class RunResult:
    """What the report knows of one run of the matrix (read from its folder by pdo.reports.report)."""

    name: str
    task: str
    method: str  # the experiment's method entry name
    seed: int
    value: float | None = None  # the ablation's x
    finished: bool = False
    stats: Mapping[str, float] = field(default_factory=dict)  # final archive stats (and final_best)


def by_seed(results: Iterable[RunResult], task: str, method: str, metric: str) -> dict[int, float]:
    """``{seed: value}`` of the finished runs of one method on one task (missing values left out)."""
    out = {}
    for r in results:
        if r.task == task and r.method == method and r.finished:
            v = number(r.stats.get(metric))
            if math.isfinite(v):
                out[r.seed] = v
    return out


@dataclass(frozen=True)
class Aggregate:
    mean: float
    std: float  # sample standard deviation (ddof = 1); NaN for fewer than two values
    n: int


def aggregate(values: Iterable[float | None]) -> Aggregate:
    xs = [v for v in (number(v) for v in values) if math.isfinite(v)]
    n = len(xs)
    if n == 0:
        return Aggregate(NAN, NAN, 0)
    mean = math.fsum(xs) / n
    std = math.sqrt(math.fsum((x - mean) ** 2 for x in xs) / (n - 1)) if n > 1 else NAN
    return Aggregate(mean, std, n)


def digits(metric: str) -> int:
    return 3 if metric == "coverage" else 1


def fmt(value: float | None, places: int = 1) -> str:
    v = number(value)
    return "–" if not math.isfinite(v) else f"{v:.{places}f}"


def fmt_aggregate(agg: Aggregate, places: int = 1) -> str:
    """``mean ± std``; the mean alone for one seed; ``–`` for none."""
    if agg.n == 0:
        return "–"
    if agg.n == 1:
        return fmt(agg.mean, places)
    return f"{agg.mean:.{places}f} ± {agg.std:.{places}f}"


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[str]], right: Sequence[bool] | None = None) -> str:
    right = right if right is not None else [i > 0 for i in range(len(header))]
    cells = [[str(c).replace("|", "\\|") for c in row] for row in rows]
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---:" if r else "---" for r in right) + " |"]
    lines += ["| " + " | ".join(row) + " |" for row in cells]
    return "\n".join(lines)


# ---------------------------------------------------------------------- Table I


def paper_key_of(entry: str, config_method: str | None, table: PaperTable | None) -> str | None:
    """The paper column of a method entry: its own name if the paper uses it (pbt, dse-ucb, ...),
    else its runs' config method; None when the paper's table has no such column (e.g. PPO)."""
    from .paper_results import canonical_method

    if table is None:
        return None
    for name in (entry, config_method):
        key = canonical_method(name)
        if key in table.values:
            return key
    return None


def table1(results: Sequence[RunResult], task: str, methods: Sequence[str], planned: Mapping[str, int],
           table: PaperTable | None = None, paper_keys: Mapping[str, str | None] | None = None) -> str:
    """Table I as markdown: a row per metric, per method our mean ± std over seeds and, in the next
    column, the paper's number (``–`` where the paper gives none). ``planned``: runs per method."""
    paper_keys = paper_keys or {}
    header = ["metric"]
    for m in methods:
        header.append(f"{m} (ours)")
        if table is not None:
            header.append(f"{m} (paper)")
    rows = []
    for metric in TABLE1_METRICS:
        row = [metric_label(metric)]
        for m in methods:
            row.append(fmt_aggregate(aggregate(by_seed(results, task, m, metric).values()), digits(metric)))
            if table is not None:
                key = paper_keys.get(m)
                paper = table.values.get(key, {}).get(metric) if key else None
                row.append(f"{paper:g}" if paper is not None else "–")  # as the paper prints it
        rows.append(row)
    seeds_row = ["seeds finished"]
    for m in methods:
        done = sum(1 for r in results if r.task == task and r.method == m and r.finished)
        seeds_row.append(f"{done} of {planned.get(m, done)}")
        if table is not None:
            seeds_row.append("5" if paper_keys.get(m) else "–")
    rows.append(seeds_row)
    return markdown_table(header, rows)


# ---------------------------------------------------------------------- claims


@dataclass(frozen=True)
class PairCheck:
    other: str
    seeds: tuple[int, ...]  # seeds where both finished
    holds: tuple[int, ...]  # of those, where the subject is strictly above


@dataclass(frozen=True)
class ClaimCheck:
    claim: Claim
    task: str
    subject: str
    pairs: tuple[PairCheck, ...]
    all_seeds: tuple[int, ...] = ()  # seeds where the subject and every other one finished
    all_holds: tuple[int, ...] = ()  # of those, where the subject is above every other one
    means_hold: bool | None = None  # on the means over seeds, above every other one
    paper_holds: bool | None = None  # on the paper's own numbers
    note: str = ""
    means: tuple[tuple[str, float], ...] = ()  # (method, mean over its finished seeds), the subject first


def pair_seeds(a: Mapping[int, float], b: Mapping[int, float]) -> list[tuple[int, float, float]]:
    """``(seed, a's value, b's value)`` for the seeds both hold, by seed number."""
    return [(s, a[s], b[s]) for s in sorted(set(a) & set(b))]


def check_above(subject: Mapping[int, float], others: Mapping[str, Mapping[int, float]]) -> tuple[
        tuple[PairCheck, ...], tuple[int, ...], tuple[int, ...], bool | None]:
    """Per other method, the paired seeds and those where ``subject`` is above; then the seeds
    every method finished and those where it is above all of them; then the same on the means."""
    pairs = []
    for name, values in others.items():
        paired = pair_seeds(subject, values)
        pairs.append(PairCheck(name, tuple(s for s, _, _ in paired), tuple(s for s, a, b in paired if a > b)))
    common = set(subject)
    for values in others.values():
        common &= set(values)
    every = tuple(sorted(common))
    above_all = tuple(s for s in every if all(subject[s] > values[s] for values in others.values()))
    means = [aggregate(v.values()).mean for v in others.values()]
    own = aggregate(subject.values()).mean
    means_hold = None if not others or not math.isfinite(own) or not all(math.isfinite(m) for m in means) else all(
        own > m for m in means)
    return tuple(pairs), every, above_all, means_hold


def _entries(token: str, entries: Sequence[str], canonical: Mapping[str, str | None],
             values: Mapping[str, float | None]) -> list[str]:
    """The experiment's entries a claim's name stands for: by the paper's method name, or for an
    ablation by its value (value>0: with diversity; value=0: without, i.e. PBT)."""
    if token == WITH_DIVERSITY:
        return [e for e in entries if (values.get(e) or 0) > 0]
    if token == WITHOUT_DIVERSITY:
        return [e for e in entries if values.get(e) is not None and values[e] == 0]
    return [e for e in entries if canonical.get(e) == token]


def task_matches(claim: Claim, task: str) -> bool:
    return claim.tasks is None or any(task.lower().startswith(t) for t in claim.tasks)


def check_claims(claims: Sequence[Claim], results: Sequence[RunResult], task: str, entries: Sequence[str],
                 canonical: Mapping[str, str | None], values: Mapping[str, float | None] | None = None,
                 table: PaperTable | None = None) -> list[ClaimCheck]:
    """Every "above" claim for the subjects and others this experiment has, per seed."""
    values = values or {}
    checks = []
    for claim in claims:
        if claim.kind != "above":
            continue
        if not task_matches(claim, task):
            checks.append(ClaimCheck(claim, task, "", (), note=f"not checked: the paper makes it for "
                                     f"{', '.join(claim.tasks)}, not {task}"))
            continue
        subjects = [e for token in claim.subjects for e in _entries(token, entries, canonical, values)]
        over = [e for token in claim.over for e in _entries(token, entries, canonical, values)] if claim.over else None
        if not subjects:
            names = ", ".join(method_label(s) for s in claim.subjects)
            checks.append(ClaimCheck(claim, task, names, (), note=f"not checked: no {names} in this experiment"))
            continue
        if over is not None and not over:
            names = ", ".join(method_label(s) for s in claim.over)
            checks.append(ClaimCheck(claim, task, "", (), note=f"not checked: no {names} in this experiment"))
            continue
        for subject in subjects:
            others = [e for e in (over if over is not None else entries) if e != subject]
            if not others:
                checks.append(ClaimCheck(claim, task, subject, (), note="not checked: nothing to compare with"))
                continue
            mine = by_seed(results, task, subject, claim.metric)
            pairs, every, above_all, means_hold = check_above(
                mine, {o: by_seed(results, task, o, claim.metric) for o in others})
            paper_holds = None
            if table is not None and claim.metric in table.metrics:  # over the others the paper's table has
                own = canonical.get(subject)
                keys = [canonical.get(o) for o in others if canonical.get(o) in table.values]
                if own in table.values and keys:
                    paper_holds = all(table.values[own][claim.metric] > table.values[k][claim.metric] for k in keys)
            means = tuple((e, aggregate(by_seed(results, task, e, claim.metric).values()).mean)
                          for e in [subject, *others])
            checks.append(ClaimCheck(claim, task, subject, pairs, every, above_all, means_hold, paper_holds,
                                     means=means))
    return checks


def _seed_list(seeds: Iterable[int]) -> str:
    seeds = list(seeds)
    return ("seed " if len(seeds) == 1 else "seeds ") + ", ".join(str(s) for s in seeds)


def claim_sentences(check: ClaimCheck, beside: Callable[[PairCheck], str] | None = None) -> list[str]:
    """The check in words: one sentence per compared method (each followed by ``beside(pair)``'s, when
    given: the report's probability of improvement), one for all of them, one on the means."""
    if check.note:
        return [check.note]
    what = metric_label(check.claim.metric)
    out = []
    for pair in check.pairs:
        n, h = len(pair.seeds), len(pair.holds)
        if n == 0:
            out.append(f"{check.subject} against {pair.other}: no seed where both finished")
        else:
            missed = [s for s in pair.seeds if s not in pair.holds]
            tail = f" (not in {_seed_list(missed)})" if missed else ""
            out.append(f"{check.subject}'s {what} is above {pair.other}'s in {h} of {n} seeds{tail}")
        if beside is not None:
            out.append(beside(pair))
    if len(check.pairs) > 1:
        n, h = len(check.all_seeds), len(check.all_holds)
        out.append(f"{check.subject}'s {what} is the highest of all {len(check.pairs) + 1} methods in {h} of {n} "
                   "seeds where all finished" if n else
                   f"no seed where {check.subject} and all {len(check.pairs)} others finished")
    if check.means_hold is not None:
        word = "above" if check.means_hold else "not above"
        others = "every other's" if len(check.pairs) > 1 else f"{check.pairs[0].other}'s"
        places = digits(check.claim.metric)
        (name, own), *rest = check.means
        values = f"{name} {fmt(own, places)}; " + ", ".join(f"{n} {fmt(m, places)}" for n, m in rest)
        out.append(f"on the means over seeds, {check.subject}'s {what} is {word} {others} ({values})")
    if check.paper_holds is not None:
        out.append(f"in the paper's own numbers it {'holds' if check.paper_holds else 'does not hold'}")
    return out


# ---------------------------------------------------------------------- trends (the ablation)


def slope(xs: Sequence[float], ys: Sequence[float]) -> float:
    """Least-squares slope of ``ys`` against ``xs``; NaN with fewer than two distinct xs."""
    x, y = np.asarray(xs, float), np.asarray(ys, float)
    if len(x) < 2 or np.ptp(x) == 0:
        return NAN
    xc = x - x.mean()
    return float((xc * (y - y.mean())).sum() / (xc * xc).sum())


@dataclass(frozen=True)
class TrendCheck:
    claim: Claim
    task: str
    seeds: tuple[int, ...]  # seeds with two or more values finished
    holds: tuple[int, ...]  # of those, where the slope has the claimed sign
    slope_of_means: float


def check_trend(claim: Claim, results: Sequence[RunResult], task: str, entries: Sequence[str],
                values: Mapping[str, float | None]) -> TrendCheck:
    """The sign of the metric's least-squares slope against the ablation value, per seed and on the means."""
    per_entry = {e: by_seed(results, task, e, claim.metric) for e in entries if values.get(e) is not None}
    seeds = sorted({s for v in per_entry.values() for s in v})
    counted, holds = [], []
    for s in seeds:
        points = [(values[e], v[s]) for e, v in per_entry.items() if s in v]
        b = slope([p[0] for p in points], [p[1] for p in points])
        if math.isfinite(b):
            counted.append(s)
            if np.sign(b) == claim.sign:
                holds.append(s)
    means = [(values[e], aggregate(v.values()).mean) for e, v in per_entry.items() if v]
    return TrendCheck(claim, task, tuple(counted), tuple(holds),
                      slope([m[0] for m in means], [m[1] for m in means]))


def trend_sentence(check: TrendCheck, axis: str) -> str:
    what, direction = metric_label(check.claim.metric), "falls" if check.claim.sign < 0 else "rises"
    if not check.seeds:
        return f"not checked: no seed with two {axis} values finished"
    missed = [s for s in check.seeds if s not in check.holds]
    tail = f" (not in {_seed_list(missed)})" if missed else ""
    return (f"{what} {direction} with {axis} (least-squares slope of that sign) in {len(check.holds)} of "
            f"{len(check.seeds)} seeds{tail}; slope of the means over seeds: {fmt(check.slope_of_means, 3)}")


# ---------------------------------------------------------------------- curves


def best_so_far(points: Iterable[tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """``(x, best)`` at each distinct x: the highest fitness among the points at x or fewer steps."""
    data = sorted((float(x), float(y)) for x, y in points if math.isfinite(number(y)) and math.isfinite(number(x)))
    xs: list[float] = []
    ys: list[float] = []
    for x, y in data:
        if xs and xs[-1] == x:
            ys[-1] = max(ys[-1], y)
        else:
            xs.append(x)
            ys.append(max(y, ys[-1]) if ys else y)
    return np.asarray(xs), np.asarray(ys)


def last_per_x(xs: Sequence[float], ys: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """For rows logged in time order (metrics.csv against min_learner_steps): the last finite y at
    each distinct x, xs sorted (x never decreases in such a log; a row that went back is dropped)."""
    out: dict[float, float] = {}
    top = -math.inf
    for x, y in zip(xs, ys, strict=True):
        x, y = number(x), number(y)
        if not (math.isfinite(x) and math.isfinite(y)) or x < top:
            continue
        top = x
        out[x] = y
    keys = sorted(out)
    return np.asarray(keys), np.asarray([out[k] for k in keys])


def hold(xs: np.ndarray, ys: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """The step function through ``(xs, ys)`` (each value held until the next x) read at ``grid``;
    NaN before the first x."""
    xs, ys, grid = np.asarray(xs, float), np.asarray(ys, float), np.asarray(grid, float)
    index = np.searchsorted(xs, grid, side="right") - 1
    out = np.full(grid.shape, NAN)
    ok = index >= 0
    out[ok] = ys[index[ok]]
    return out


def common_grid(curves: Sequence[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """The union of the curves' x points from the latest first point to the earliest last point."""
    curves = [c for c in curves if len(c[0])]
    if not curves:
        return np.asarray([])
    start, end = max(float(c[0][0]) for c in curves), min(float(c[0][-1]) for c in curves)
    points = np.unique(np.concatenate([np.asarray(c[0], float) for c in curves]))
    return points[(points >= start) & (points <= end)]


@dataclass(frozen=True)
class Band:
    x: np.ndarray
    mean: np.ndarray
    std: np.ndarray  # sample std over seeds (ddof = 1); NaN for one seed
    n: int


def band(curves: Sequence[tuple[np.ndarray, np.ndarray]]) -> Band:
    """Mean and sample std over seeds of step-function curves, on their common grid."""
    curves = [c for c in curves if len(c[0])]
    grid = common_grid(curves)
    if not curves or not len(grid):
        empty = np.asarray([])
        return Band(empty, empty, empty, len(curves))
    stack = np.vstack([hold(x, y, grid) for x, y in curves])
    std = stack.std(axis=0, ddof=1) if len(curves) > 1 else np.full(len(grid), NAN)
    return Band(grid, stack.mean(axis=0), std, len(curves))


def cumulative(xs: Iterable[float]) -> tuple[np.ndarray, np.ndarray]:
    """``(x sorted, 1..n)``: how many events happened at or before each x."""
    data = np.sort(np.asarray([v for v in (number(x) for x in xs) if math.isfinite(v)], float))
    return data, np.arange(1, len(data) + 1, dtype=float)


# ---------------------------------------------------------------------- archives and cells


def grid_image(dims: Sequence[int], cells: Iterable[tuple[int, float]]) -> np.ndarray | None:
    """The fitness of each cell of a 1-D (one row) or 2-D grid, NaN where empty; None for more dims."""
    dims = list(dims)
    if not dims or len(dims) > 2:
        return None
    shape = dims if len(dims) == 2 else [1, dims[0]]
    image = np.full(shape, NAN)
    for cell, fitness in cells:
        image[np.unravel_index(int(cell), shape)] = float(fitness)
    return image


def shared_limits(images: Iterable[np.ndarray]) -> tuple[float, float]:
    """One colour scale for every archive: the lowest and highest elite over all of them."""
    finite = [im[np.isfinite(im)] for im in images]
    values = np.concatenate(finite) if finite else np.asarray([])
    if not len(values):
        return NAN, NAN
    low, high = float(values.min()), float(values.max())
    return (low - 0.5, high + 0.5) if low == high else (low, high)


def farthest_cells(coords: np.ndarray, fitness: Sequence[float], k: int = 4) -> list[int]:
    """Farthest-point sampling over grid coordinates: the fittest elite first, then each time the one
    whose nearest chosen elite is farthest (Euclidean, in cells); ties to the fitter, then the earlier
    one. Returns indices into ``coords``; fewer than ``k`` when there are fewer elites."""
    coords, fitness = np.asarray(coords, float), np.asarray(fitness, float)
    n = len(coords)
    if n == 0 or k < 1:
        return []
    order = sorted(range(n), key=lambda i: (-fitness[i], i))  # the tie-break order
    rank = {i: r for r, i in enumerate(order)}
    chosen = [order[0]]
    nearest = np.linalg.norm(coords - coords[chosen[0]], axis=1)
    while len(chosen) < min(k, n):
        best = max((i for i in order if i not in chosen), key=lambda i: (nearest[i], -rank[i]))
        chosen.append(best)
        nearest = np.minimum(nearest, np.linalg.norm(coords - coords[best], axis=1))
    return chosen


# ---------------------------------------------------------------------- reproducing the experiment


def reproducible_spec(spec: Mapping, runs: Sequence[Mapping], base: str | Path) -> dict | None:
    """The spec with each method's config as a path relative to ``base``, the folder the spec file
    goes to (``{task}`` put back where the runs' configs differ only by the task name): an experiment
    spec's configs are read relative to its own folder, so it runs from anywhere and in a moved
    checkout; None when a method's configs do not fit one pattern."""
    out = {k: v for k, v in spec.items()}
    methods = []
    for method in spec["methods"]:
        configs = {r["task"]: r["config"] for r in runs if r["method"] == method["name"]}
        if not configs:
            return None
        paths = set(configs.values())
        if len(paths) == 1:
            pattern = paths.pop()
        else:
            task, path = next(iter(configs.items()))
            if task not in path:
                return None
            head, _, tail = path.rpartition(task)  # the last occurrence: the file name's, as a rule
            pattern = f"{head}{{task}}{tail}"
            if any(pattern.replace("{task}", t) != p for t, p in configs.items()):
                return None
        methods.append({**method, "config": shown_path(pattern, base)})
    out["methods"] = methods
    return out
