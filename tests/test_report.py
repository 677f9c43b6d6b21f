"""``pdo report``: the pure math against hand-worked numbers, reports of fabricated experiment
folders (known numbers in their summary.json, submissions.csv, metrics.csv), and one real tiny
dogfight experiment run by the runner, reported with its archive and four flown agents."""

import math
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

from pdo.config.loader import dump_config
from pdo.experiments.spec import ExperimentSpec, plan, run_dir
from pdo.records.provenance import source_revision
from pdo.records.summary import Summary
from pdo.reports import report
from pdo.reports.paper_results import ABLATION_CLAIMS, DOGFIGHT_TABLE1, canonical_method
from pdo.reports.tables import (
    RunResult,
    aggregate,
    band,
    best_so_far,
    check_above,
    check_claims,
    check_trend,
    claim_sentences,
    farthest_cells,
    fmt_aggregate,
    grid_image,
    hold,
    last_per_x,
    reproducible_spec,
    shared_limits,
    slope,
)
from pdo.wire.protocol import ArchiveStatsReply

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke"


# ---------------------------------------------------------------------- pure math


def test_mean_and_sample_std_over_seeds():
    agg = aggregate([10.0, 20.0, 30.0, None, float("nan")])  # missing values are left out
    assert (agg.mean, agg.std, agg.n) == (20.0, 10.0, 3)  # sqrt((100 + 0 + 100) / (3 - 1))
    assert fmt_aggregate(agg) == "20.0 ± 10.0"
    one = aggregate([7.0])
    assert one.n == 1 and math.isnan(one.std) and fmt_aggregate(one) == "7.0"
    assert fmt_aggregate(aggregate([])) == "–"


def test_claims_pair_seeds_by_number_and_ties_are_not_above():
    pdo = {0: 5.0, 1: 3.0, 2: 9.0}
    others = {"pbt": {0: 4.0, 1: 4.0, 3: 100.0}, "dvd": {0: 1.0, 1: 1.0, 2: 9.0}}
    pairs, every, above_all, means_hold = check_above(pdo, others)
    assert (pairs[0].other, pairs[0].seeds, pairs[0].holds) == ("pbt", (0, 1), (0,))  # seed 3: pbt's alone
    assert (pairs[1].seeds, pairs[1].holds) == ((0, 1, 2), (0, 1))  # seed 2 is a tie
    assert (every, above_all) == ((0, 1), (0,))
    assert means_hold is False  # 17/3 against pbt's 36


def test_best_so_far_is_the_running_max_over_every_learner():
    learner0 = [(0, -5.0), (10, -3.0), (20, -4.0)]
    learner1 = [(0, -6.0), (10, -1.0), (20, -2.0)]
    x, y = best_so_far(learner0 + learner1)
    assert x.tolist() == [0, 10, 20] and y.tolist() == [-5.0, -1.0, -1.0]


def test_curves_align_as_step_functions_on_the_common_grid():
    a = (np.array([0.0, 10.0, 20.0]), np.array([1.0, 2.0, 3.0]))
    b = (np.array([0.0, 5.0, 15.0, 30.0]), np.array([0.0, 4.0, 4.0, 8.0]))
    assert hold(*a, np.array([-1.0, 0.0, 9.9, 10.0, 25.0])).tolist()[1:] == [1.0, 1.0, 2.0, 3.0]
    assert math.isnan(hold(*a, np.array([-1.0]))[0])
    result = band([a, b])
    # grid: both curves' points from 0 to 20 (b's 30 lies past a's end); a held 1,1,2,2,3 and b 0,4,4,4,4
    assert result.x.tolist() == [0, 5, 10, 15, 20] and result.n == 2
    assert result.mean.tolist() == [0.5, 2.5, 3.0, 3.0, 3.5]
    assert np.allclose(result.std, np.array([1, 3, 2, 2, 1]) / math.sqrt(2))


def test_metric_rows_keep_the_last_value_at_each_step():
    x, y = last_per_x(["0", "0", "128", "128", "256"], ["", "-5", "-4", "-3", "-2"])
    assert x.tolist() == [0, 128, 256] and y.tolist() == [-5.0, -3.0, -2.0]


def test_farthest_cells_start_at_the_fittest_and_spread():
    coords = np.array([(0, 0), (9, 9), (0, 9), (9, 0), (5, 5), (4, 4)])
    fitness = [1.0, 0.0, 0.0, 0.0, 5.0, 0.0]
    # (5,5) is the fittest; (0,0) is farthest from it (sqrt 50); then (0,9) and (9,0) tie at sqrt 41 from
    # their nearest chosen cell, equally fit: the earlier one, (0,9); then (9,0) at sqrt 41 beats (9,9) at sqrt 32
    assert farthest_cells(coords, fitness, 4) == [4, 0, 2, 3]
    assert farthest_cells(coords[:2], fitness[:2], 4) == [0, 1]  # fewer elites than asked
    assert farthest_cells(np.zeros((0, 2)), [], 4) == []


def test_archives_share_one_colour_scale():
    a = grid_image([2, 3], [(0, 1.0), (5, 4.0)])
    b = grid_image([2, 3], [(2, -2.0)])
    assert a.shape == (2, 3) and a[0, 0] == 1.0 and a[1, 2] == 4.0 and np.isnan(a[0, 1])
    assert shared_limits([a, b]) == (-2.0, 4.0)
    assert grid_image([4], [(3, 1.0)]).shape == (1, 4)  # a 1-D grid: one row
    assert grid_image([2, 2, 2], []) is None


def test_the_spec_is_made_reproducible_with_configs_relative_to_its_file():
    spec = {"name": "m", "tasks": ["hopper", "ant"], "methods": [{"name": "pdo", "config": "../x/{task}-pdo.yaml"},
                                                                 {"name": "pbt", "config": "pbt.yaml"}]}
    runs = [{"task": t, "method": "pdo", "config": f"/ant/x/{t}-pdo.yaml"} for t in ("hopper", "ant")]
    runs += [{"task": t, "method": "pbt", "config": "/c/e/pbt.yaml"} for t in ("hopper", "ant")]
    out = reproducible_spec(spec, runs, base="/c/runs/exp1")  # where reproduce.yaml goes
    assert [m["config"] for m in out["methods"]] == ["../../../ant/x/{task}-pdo.yaml", "../../e/pbt.yaml"]
    runs[0]["config"] = "/c/y/hopper-pdo.yaml"  # no one pattern: the runs' own commands instead
    assert reproducible_spec(spec, runs, base="/c/runs/exp1") is None
    assert spec["methods"][0]["config"] == "../x/{task}-pdo.yaml"  # the input is not changed


def test_the_papers_table_and_its_claims():
    assert DOGFIGHT_TABLE1.values["pdo"] == {"max_fitness": 972, "qd_score": 39201, "num_elites": 50.8}
    assert DOGFIGHT_TABLE1.values["pbt"] == {"max_fitness": 968, "qd_score": 21032, "num_elites": 20.2}
    assert [canonical_method(n) for n in ("DSE-UCB", "dse_ucb", "edo-cs", "PDO", "ppo", "mine")] == [
        "dse_ucb", "dse_ucb", "edo_cs", "pdo", "ppo", None]
    # the paper's own numbers satisfy its claims (PPO, which has no column, aside): checked as ours are
    entries = [*DOGFIGHT_TABLE1.values, "ppo"]
    canonical = {e: e for e in entries}
    checks = check_claims(DOGFIGHT_TABLE1.claims, [], "dogfight", entries, canonical, table=DOGFIGHT_TABLE1)
    assert len(checks) == 4 and all(c.paper_holds for c in checks)
    assert "in the paper's own numbers it holds" in claim_sentences(checks[0])


def test_the_trend_is_the_sign_of_the_least_squares_slope():
    assert slope([0, 1, 2], [3, 1, -1]) == -2.0
    assert math.isnan(slope([5, 5], [1, 2]))
    values = {"a": 0.0, "b": 10.0}
    results = [RunResult("r", "t", "a", 0, 0.0, True, {"min_fitness": 1.0}),
               RunResult("r", "t", "b", 0, 10.0, True, {"min_fitness": -1.0}),
               RunResult("r", "t", "a", 1, 0.0, True, {"min_fitness": 1.0}),
               RunResult("r", "t", "b", 1, 10.0, False, {"min_fitness": -9.0})]  # unfinished: left out
    trend = check_trend(ABLATION_CLAIMS[2], results, "t", ["a", "b"], values)
    assert (trend.seeds, trend.holds) == ((0,), (0,)) and trend.slope_of_means == pytest.approx(-0.2)


# ---------------------------------------------------------------------- fabricated experiment folders


def _stats(max_fitness, num_elites, qd, qd_raw, min_fitness=None, cells=40, offset=0.0, qd_min=None):
    low = max_fitness - 10 if min_fitness is None else min_fitness
    return ArchiveStatsReply(kind="grid", num_elites=num_elites, num_cells=cells, coverage=num_elites / cells,
                             qd_score=qd, qd_score_raw=qd_raw, qd_offset=offset, qd_score_min=qd_min,
                             max_fitness=max_fitness, min_fitness=low, mean_fitness=(max_fitness + low) / 2)


def _fabricate(out: Path, spec: dict, runs: dict) -> None:
    """plan.json for ``spec``, and for each run name in ``runs`` a run folder: config.yaml, summary.json
    (``stats``, finished unless ``finished=False``), learners/<i>/submissions.csv, metrics.csv."""
    the_plan = plan(ExperimentSpec.model_validate(spec), SMOKE)
    out.mkdir(parents=True)
    (out / "plan.json").write_text(the_plan.to_json())
    for run in the_plan.runs:
        if run.name not in runs:
            continue  # never started
        fields = runs[run.name]
        directory = run_dir(out, run)
        directory.mkdir(parents=True)
        config = run.resolve()
        (directory / "config.yaml").write_text(dump_config(config))
        budget = config.budget.env_steps_per_learner
        steps = [budget if fields.get("finished", True) else budget // 2] * config.population
        Summary.of_run(config, steps, mode="processes", run_dir=str(directory), stats=fields["stats"], rounds=5,
                       exploitations=2, wall_s=12.5, source_revision="0123abcd-dirty").save(directory)
        for i, points in enumerate(fields.get("learners", [])):
            (directory / "learners" / str(i)).mkdir(parents=True)
            lines = ["id,env_steps,fitness,inserted,cell"] + [f"l{i}-{k},{x},{y},0," for k, (x, y) in enumerate(points)]
            (directory / "learners" / str(i) / "submissions.csv").write_text("\n".join(lines) + "\n")
        if "metrics" in fields:
            lines = ["elapsed_s,min_learner_steps,max_fitness,min_fitness,num_elites,qd_score"]
            lines += [f"{k},{x},{a},{b},{n},{q}" for k, (x, a, b, n, q) in enumerate(fields["metrics"])]
            (directory / "metrics.csv").write_text("\n".join(lines) + "\n")


def _table_row(text: str, label: str) -> list[str]:
    line = next(line for line in text.splitlines() if line.startswith(f"| {label} |"))
    return [c.strip() for c in line.strip("|").split("|")][1:]


#: rliable's bootstrap resamples in the fabricated reports: what they check does not depend on it (the
#: report's default, 2000, costs seconds per estimate on a loaded 2-core machine)
FAST = ["--reps", "200"]


def _rliable_row(text: str, label: str) -> list[tuple[float, float, float] | str]:
    """A row of the rliable IQM table: ``(iqm, low, high)`` per method, or the cell as written."""
    section = text.split("Robust statistics (rliable)", 1)[1]
    out = []
    for cell in _table_row(section, label):
        match = re.fullmatch(r"(-?[\d.]+) \[(-?[\d.]+), (-?[\d.]+)\]", cell)
        out.append(tuple(float(g) for g in match.groups()) if match else cell)
    return out


TABLE1_SPEC = {"name": "fab", "description": "A fabricated Table I.", "report": "table1", "paper": "dogfight_table1",
               "tasks": ["pendulum"], "seeds": [0, 1, 2],
               "methods": [{"name": "pbt", "config": "pbt-pendulum.yaml"},
                           {"name": "pdo", "config": "pdo-pendulum.yaml"},
                           {"name": "dse-ucb", "config": "dse-ucb-pendulum.yaml"}],
               "set": ["budget.env_steps_per_learner=256"]}
TABLE1_RUNS = {
    "pendulum-pbt-s0": {"stats": _stats(100.0, 10, 1000.0, 500.0, qd_min=300.0)},
    "pendulum-pbt-s1": {"stats": _stats(110.0, 12, 1200.0, 600.0, qd_min=500.0)},
    "pendulum-pbt-s2": {"stats": _stats(120.0, 14, 1400.0, 700.0)},  # an older summary: no archive-min reading
    "pendulum-pdo-s0": {"stats": _stats(130.0, 20, 3000.0, 1000.0)},
    "pendulum-pdo-s1": {"stats": _stats(105.0, 22, 2000.0, 900.0)},
    "pendulum-pdo-s2": {"stats": _stats(999.0, 39, 9999.0, 9999.0), "finished": False},  # stopped half-way
    "pendulum-dse-ucb-s0": {"stats": _stats(90.0, 15, 1500.0, 800.0)},
    "pendulum-dse-ucb-s1": {"stats": _stats(140.0, 25, 2500.0, 1000.0)},
    # pendulum-dse-ucb-s2: never started
}


def test_table1_of_a_fabricated_experiment(tmp_path, monkeypatch):
    out = tmp_path / "fab"
    _fabricate(out, TABLE1_SPEC, TABLE1_RUNS)
    monkeypatch.chdir(tmp_path)  # where the user stands
    assert report.main([str(out), *FAST]) == 0
    text = (out / "report.md").read_text()
    # our mean ± sample std over the finished seeds, the paper's number beside each; pdo s2 (999) is unfinished
    assert _table_row(text, "metric") == ["pbt (ours)", "pbt (paper)", "pdo (ours)", "pdo (paper)", "dse-ucb (ours)",
                                          "dse-ucb (paper)"]
    assert _table_row(text, "max fitness") == ["110.0 ± 10.0", "968", "117.5 ± 17.7", "972", "115.0 ± 35.4", "634"]
    # the footnote's two readings, each labelled; the paper's number beside the fixed offset only
    assert _table_row(text, "QD-score (archive-min offset)")[:2] == ["400.0 ± 141.4", "–"]
    assert _table_row(text, "QD-score (fixed offset)") == ["1200.0 ± 200.0", "21032", "2500.0 ± 707.1", "39201",
                                                     "2000.0 ± 707.1", "35724"]
    assert _table_row(text, "QD-score (raw)") == ["600.0 ± 100.0", "–", "950.0 ± 70.7", "–", "900.0 ± 141.4", "–"]
    assert _table_row(text, "coverage (elites)") == ["12.0 ± 2.0", "20.2", "21.0 ± 1.4", "50.8", "20.0 ± 7.1", "40"]
    assert _table_row(text, "coverage (fraction)") == ["0.300 ± 0.050", "–", "0.525 ± 0.035", "–", "0.500 ± 0.177",
                                                       "–"]
    assert _table_row(text, "seeds finished") == ["3 of 3", "5", "2 of 3", "5", "2 of 3", "5"]
    # the claims, seed by seed: pdo 130/105 against pbt 100/110 and dse-ucb 90/140
    assert "pdo's max fitness is above pbt's in 1 of 2 seeds (not in seed 1)" in text
    assert "pdo's max fitness is above dse-ucb's in 1 of 2 seeds (not in seed 1)" in text
    assert "pdo's max fitness is the highest of all 3 methods in 1 of 2 seeds where all finished" in text
    assert ("on the means over seeds, pdo's max fitness is above every other's (pdo 117.5; pbt 110.0, "
            "dse-ucb 115.0)") in text
    assert "pdo's coverage (elites) is above pbt's in 2 of 2 seeds" in text
    assert "pdo's coverage (elites) is above dse-ucb's in 1 of 2 seeds (not in seed 1)" in text
    assert "pdo's QD-score (fixed offset) is above pbt's in 2 of 2 seeds" in text
    assert "in the paper's own numbers it holds" in text
    # rliable: the IQM (the mean below four seeds) of each Table I row, its 95% CI around it
    assert "IQM [95% CI] | pbt | pdo | dse-ucb |" in text and "(200 resamples, seed 0)" in text
    max_fitness = _rliable_row(text, "max fitness")
    assert [m[0] for m in max_fitness] == [110.0, 117.5, 115.0]  # pdo s2's 999 is unfinished: left out
    assert all(low <= value <= high and low < high for value, low, high in max_fitness)
    assert max_fitness[1][1:] == (105.0, 130.0)  # two runs: the bootstrap's ends are the runs
    assert [m[0] for m in _rliable_row(text, "coverage (elites)")] == [12.0, 21.0, 20.0]
    assert _rliable_row(text, "QD-score (archive-min offset)")[1:] == ["–", "–"]  # no such reading
    assert _table_row(text.split("Robust statistics (rliable)", 1)[1], "seeds") == ["3", "2", "2"]
    # its performance profiles, a panel per Table I row
    assert (out / "figures" / "profiles-pendulum.png").stat().st_size > 1000
    assert "![performance profiles, pendulum](figures/profiles-pendulum.png)" in text
    # P(pdo > other) beside each seed count: max fitness 130, 105 against pbt's 100, 110, 120 wins 4 of the
    # 6 pairs, against dse-ucb's 90, 140 2 of 4; coverage 20, 22 beats all of pbt's 10, 12, 14, in every resample
    assert ("pdo's max fitness is above pbt's in 1 of 2 seeds (not in seed 1)\n  - P(pdo > pbt) = 0.67 ["
            in text)
    assert "  - P(pdo > dse-ucb) = 0.50 [0.00, 1.00] (rliable's probability of improvement" in text
    assert ("pdo's coverage (elites) is above pbt's in 2 of 2 seeds\n  - P(pdo > pbt) = 1.00 [1.00, 1.00] "
            "(rliable's probability of improvement, 95% CI, over all 2 x 3 pairs of runs)") in text
    # QD-score: 3000, 2000 against dse-ucb's 1500, 2500: 3 of 4 pairs
    assert "dse-ucb's in 1 of 2 seeds (not in seed 1)\n  - P(pdo > dse-ucb) = 0.75 [" in text
    # the header: every run's state, the unfinished ones named, the command that reproduces it
    assert "A fabricated Table I." in text and "7 of 9 runs finished" in text
    assert "| pendulum-pdo-s2 | pendulum | pdo | 2 | unfinished |" in text
    assert "| pendulum-dse-ucb-s2 | pendulum | dse-ucb | 2 | not started |" in text
    assert "not finished): pendulum-pdo-s2, pendulum-dse-ucb-s2" in text
    # from where the user stands (issue 28): no absolute path of this machine in any generated file
    assert "pdo experiment fab/reproduce.yaml --out fab" in text
    for generated in (out / "report.md", out / "reproduce.yaml"):
        assert not re.findall(r"(?:^|[\s`'\"(])/[A-Za-z]", generated.read_text()), generated
    config_hash = Summary.load(out / "runs" / "pendulum-pbt-s0").config_hash
    assert f"`{config_hash[:12]}`" in text and "torch " in text
    assert "Source (every run with a summary): `0123abcd-dirty`." in text
    assert (out / "figures" / "dynamics-pendulum.png").exists()
    # the reproduce file plans the same runs as plan.json
    from pdo.experiments.spec import Plan, load_spec

    again = plan(load_spec(out / "reproduce.yaml"), out)
    assert again.runs == Plan.read(out).runs


def _learners(*finals):
    """Two learners' evaluations whose running max ends at ``finals[k]`` for learner k."""
    return [[(0, -20.0), (128, final - 3), (256, final)] for final in finals]


CURVES_SPEC = {"name": "fab-curves", "report": "curves", "tasks": ["hopper"], "seeds": [0, 1],
               "methods": [{"name": "pbt", "config": "pbt-pendulum.yaml"},
                           {"name": "pdo", "config": "pdo-pendulum.yaml"},
                           {"name": "ppg", "config": "ppg-pendulum.yaml"}],
               "set": ["budget.env_steps_per_learner=256"]}
CURVES_RUNS = {  # final best returns: pbt -2, -3; pdo 0, -4; ppg -1, -6
    "hopper-pbt-s0": {"stats": _stats(0.0, 3, 0.0, 0.0), "learners": _learners(-2.0, -5.0)},
    "hopper-pbt-s1": {"stats": _stats(0.0, 3, 0.0, 0.0), "learners": _learners(-3.0, -3.0)},
    "hopper-pdo-s0": {"stats": _stats(0.0, 3, 0.0, 0.0), "learners": _learners(-1.0, 0.0)},
    "hopper-pdo-s1": {"stats": _stats(0.0, 3, 0.0, 0.0), "learners": _learners(-4.0, -9.0)},
    "hopper-ppg-s0": {"stats": _stats(0.0, 3, 0.0, 0.0), "learners": _learners(-1.0)},
    "hopper-ppg-s1": {"stats": _stats(0.0, 3, 0.0, 0.0), "learners": _learners(-6.0)},
}


def test_the_mujoco_figure_of_a_fabricated_experiment(tmp_path):
    out = tmp_path / "fab"
    _fabricate(out, CURVES_SPEC, CURVES_RUNS)
    assert report.main([str(out), *FAST]) == 0
    text = (out / "report.md").read_text()
    assert (out / "figures" / "curves.png").exists()
    assert _table_row(text, "pbt")[:2] == ["2", "-2.5 ± 0.7"]
    assert _table_row(text, "pdo")[:2] == ["2", "-2.0 ± 2.8"]  # std of 0 and -4
    assert _table_row(text, "ppg")[:2] == ["2", "-3.5 ± 3.5"]
    assert "pbt's final best return is above ppg's in 1 of 2 seeds (not in seed 0)" in text
    assert "pdo's final best return is above ppg's in 2 of 2 seeds" in text
    assert "not checked: no DvD, DSE-UCB, DDES in this experiment" in text
    # rliable on the same final values: the IQM of two seeds is their mean; P(pdo > ppg): 0 > -1, 0 > -6, -4 > -6
    assert [m[0] for m in _rliable_row(text, "final best return")] == [-2.5, -2.0, -3.5]
    assert "pdo's final best return is above ppg's in 2 of 2 seeds\n  - P(pdo > ppg) = 0.75 [" in text
    assert (out / "figures" / "profiles-hopper.png").exists() and "figures/profiles-hopper.png" in text


ABLATION_SPEC = {"name": "fab-ablation", "report": "ablation", "ablation": "diversity epochs", "tasks": ["dogfight"],
                 "seeds": [0, 1], "set": ["budget.env_steps_per_learner=256"],
                 "methods": [{"name": "pbt", "config": "pbt-pendulum.yaml", "value": 0},
                             {"name": "pdo-e5", "config": "pdo-pendulum.yaml", "value": 5,
                              "set": ["diversity.epochs=5"]},
                             {"name": "pdo-e20", "config": "pdo-pendulum.yaml", "value": 20}]}
METRICS = [(0, -30, -30, 1, 10), (128, -20, -25, 3, 30), (256, -10, -20, 5, 50)]
ABLATION_RUNS = {  # min fitness: value 0: -10, -13; value 5: -14, -11; value 20: -20, -12
    "dogfight-pbt-s0": {"stats": _stats(0.0, 5, 0.0, 0.0, min_fitness=-10.0), "metrics": METRICS},
    "dogfight-pbt-s1": {"stats": _stats(0.0, 6, 0.0, 0.0, min_fitness=-13.0), "metrics": METRICS},
    "dogfight-pdo-e5-s0": {"stats": _stats(0.0, 8, 0.0, 0.0, min_fitness=-14.0), "metrics": METRICS},
    "dogfight-pdo-e5-s1": {"stats": _stats(0.0, 5, 0.0, 0.0, min_fitness=-11.0), "metrics": METRICS},
    "dogfight-pdo-e20-s0": {"stats": _stats(0.0, 9, 0.0, 0.0, min_fitness=-20.0), "metrics": METRICS},
    "dogfight-pdo-e20-s1": {"stats": _stats(0.0, 9, 0.0, 0.0, min_fitness=-12.0), "metrics": METRICS},
}


def test_the_ablation_of_a_fabricated_experiment(tmp_path):
    out = tmp_path / "fab"
    _fabricate(out, ABLATION_SPEC, ABLATION_RUNS)
    assert report.main([str(out), "--no-trajectories", *FAST]) == 0
    text = (out / "report.md").read_text()
    for name in ("ablation-final-dogfight.png", "ablation-curves-dogfight.png"):
        assert (out / "figures" / name).exists()
    assert _table_row(text, "pdo-e20 (20)")[:3] == ["2", "0.0 ± 0.0", "-16.0 ± 5.7"]  # min fitness -20, -12
    assert "pdo-e5's coverage (elites) is above pbt's in 1 of 2 seeds (not in seed 1)" in text
    assert "pdo-e20's coverage (elites) is above pbt's in 2 of 2 seeds" in text
    # P: coverage 8, 5 against 5, 6: 8 > 5, 8 > 6, 5 = 5 (one half) of 4 pairs; equal QD-scores: one half
    assert "is above pbt's in 1 of 2 seeds (not in seed 1)\n  - P(pdo-e5 > pbt) = 0.62 [" in text
    assert "  - P(pdo-e20 > pbt) = 0.50 [0.50, 0.50] (rliable's" in text
    assert [m[0] for m in _rliable_row(text, "min fitness")] == [-11.5, -12.5, -16.0]
    assert (out / "figures" / "profiles-dogfight.png").exists()
    # slopes of min fitness against 0, 5, 20: seed 0 (-10, -14, -20) falls, seed 1 (-13, -11, -12) rises
    # (+5 / 216.7); the means (-11.5, -12.5, -16) fall at -49.17 / 216.67 = -0.227 per epoch
    assert ("min fitness falls with diversity epochs (least-squares slope of that sign) in 1 of 2 seeds (not in "
            "seed 1); slope of the means over seeds: -0.227") in text


SEEDS_SPEC = {**TABLE1_SPEC, "name": "fab-seeds", "seeds": [0, 1, 2, 3, 4, 5],
              "methods": TABLE1_SPEC["methods"][:2]}
SEEDS_RUNS = {f"pendulum-{m}-s{k}": {"stats": _stats(100.0 + 7.3 * k ** 1.5 + 11 * (m == "pdo"), 10 + 3 * k,
                                                     500.0 + 97 * k ** 1.2, 900.0 - 13 * k)}
              for m in ("pbt", "pdo") for k in range(6)}


@pytest.mark.long  # 13 s: in `pytest -m long` (CI runs it), to keep the default suite under 10 minutes
def test_the_report_is_the_same_when_generated_twice(tmp_path):
    """Six seeds of spread values: bootstrap CIs that move with the draws, so only the seeding keeps them."""
    out = tmp_path / "fab"
    _fabricate(out, SEEDS_SPEC, SEEDS_RUNS)
    assert report.main([str(out), "--no-trajectories", *FAST]) == 0
    first, figure = (out / "report.md").read_text(), (out / "figures" / "profiles-pendulum.png").read_bytes()
    np.random.random_sample(17)  # noqa: NPY002 - whatever the caller left in the global generator rliable uses
    assert report.main([str(out), "--no-trajectories", *FAST]) == 0
    assert (out / "report.md").read_text() == first
    assert (out / "figures" / "profiles-pendulum.png").read_bytes() == figure
    # six seeds: the IQM cuts one at each end (pbt's max fitness 100 + 7.3 k^1.5, k = 1..4 kept)
    assert _rliable_row(first, "max fitness")[0][0] == pytest.approx(
        np.mean([100 + 7.3 * k ** 1.5 for k in range(1, 5)]), abs=0.05)
    assert "over all 6 x 6 pairs of runs" in first


def test_a_folder_without_a_plan_is_refused(tmp_path):
    with pytest.raises(SystemExit, match="not an experiment folder"):
        report.main([str(tmp_path)])


# ---------------------------------------------------------------------- a real experiment, end to end

# fitness from the shaped reward: dense and seed-dependent in 60 steps (the eval reward stays 0 that short)
TINY_DOGFIGHT = ["population=2", "env.num_envs=1", "env.eval_episodes=1", "env.kwargs.max_steps=60",
                 "env.eval_kwargs.max_steps=60", "env.eval_kwargs.reward_mode=shaped", "learner.ppo.num_steps=32",
                 "learner.ppo.minibatch_size=32",
                 "learner.ppo.update_epochs=1", "learner.ppo.hidden_sizes=[8,8]", "learner.ppo.learning_rate=0.01",
                 "learner.eval_interval=1", "budget.env_steps_per_learner=64", "diversity.epochs=2",
                 "diversity.states_per_batch=16", "diversity.state_buffer_size=64", "diversity.learning_rate=0.05",
                 "exploitation.start_steps=32", "logging.tensorboard=false", "archive.dims=[20,20]"]


@pytest.mark.long  # 28 s: in `pytest -m long` (CI runs it), to keep the default suite under 10 minutes
def test_a_tiny_dogfight_experiment_reported(tmp_path):
    """The folder the runner makes (tests/test_experiment.py runs the runner itself), its runs run
    here in this process: the runner's subprocesses would double this test's time."""
    import pdo
    from pdo.experiments.runner import prepare

    spec, out = tmp_path / "dog.yaml", tmp_path / "out"
    sets = ", ".join(f'"{s}"' for s in TINY_DOGFIGHT)
    spec.write_text(f"name: dog\ndescription: a tiny dogfight\nreport: table1\nmode: serial\ntasks: [dogfight]\n"
                    f"seeds: [0, 1]\nmethods: [{{name: pdo, config: {ROOT / 'configs/dogfight/pdo.yaml'}}}]\n"
                    f"set: [{sets}]\n")
    the_plan, out = prepare(spec, out)
    for run in the_plan.runs:
        pdo.run(run.config, mode="serial", run_dir=run_dir(out, run), overrides=list(run.overrides))

    assert report.main([str(out), "--no-trajectories"]) == 0
    text = (out / "report.md").read_text()
    assert "Not flown (--no-trajectories)" in text and not (out / "trajectories").exists()

    assert report.main([str(out)]) == 0
    text = (out / "report.md").read_text()
    assert "2 of 2 runs finished" in text and "| pdo (ours) | pdo (paper) |" in text and "| 972 |" in text
    assert "not checked: no PBT in this experiment" in text and "not checked: nothing to compare with" in text
    for name in ("archives-dogfight.png", "dynamics-dogfight.png", "trajectories-dogfight.png"):
        assert (out / "figures" / name).stat().st_size > 1000
        assert f"figures/{name}" in text
    acmi = sorted((out / "trajectories").glob("*.acmi"))
    elites = Summary.load(out / "runs" / "dogfight-pdo-s0").stats.num_elites
    assert len(acmi) == min(4, elites) >= 2 and all(p.read_text().startswith("FileType=text/acmi") for p in acmi)
    assert all(f"trajectories/{p.name}" in text for p in acmi)
    # each agent flies its run's first evaluation episode: with one eval episode, its return is the stored fitness
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in text.splitlines() if line.startswith("| (")]
    assert len(rows) == len(acmi) and len({row[2] for row in rows}) > 1  # distinct agents, distinct fitness
    assert all(row[2] == row[3] for row in rows)


def test_the_source_revision_is_the_checkouts_commit_and_says_when_it_was_changed(tmp_path):
    def git(*args):
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True)

    assert source_revision(tmp_path) == ""  # not a checkout
    git("init", "-q")
    (tmp_path / "a.py").write_text("x = 1\n")
    git("add", "a.py")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "one")
    head = subprocess.run(["git", "-C", str(tmp_path), "rev-parse", "HEAD"], capture_output=True, text=True,
                          check=True).stdout.strip()
    assert source_revision(tmp_path) == head and len(head) == 40
    (tmp_path / "new.py").write_text("untracked\n")
    assert source_revision(tmp_path) == head  # untracked files are not the source that ran
    (tmp_path / "a.py").write_text("x = 2\n")
    assert source_revision(tmp_path) == head + "-dirty"
    (tmp_path / "sub").mkdir()
    assert source_revision(tmp_path / "sub") == ""  # inside a repository, not a checkout of its own


def test_the_default_source_revision_is_this_checkouts():
    """Without a root, the checkout the package runs from (the summary's): it went blank when the module
    moved a folder down (issue 27), and every run recorded "" as its source."""
    root = Path(__file__).resolve().parents[1]
    if not (root / ".git").exists():
        pytest.skip("not a git checkout (an unpacked sdist)")
    head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                          check=True).stdout.strip()
    assert source_revision().removesuffix("-dirty") == head


# ---------------------------------------------------------------------- the diversity term's diagnostics

def _diagnostic_rows(steps, **columns):
    """metrics.csv rows: min_learner_steps and each diagnostic column's values ('' where absent)."""
    return [{"min_learner_steps": x, **{k: v[n] for k, v in columns.items()}} for n, x in enumerate(steps)]


DIAGNOSTICS_SPEC = {"name": "fab-diag", "report": "table1", "tasks": ["pendulum"], "seeds": [0, 1],
                    "methods": [{"name": "pdo", "config": "pdo-pendulum.yaml"},
                                {"name": "dse-ucb", "config": "dse-ucb-pendulum.yaml"}],
                    "set": ["budget.env_steps_per_learner=256"]}
STEPS = [0, 128, 256]
DIAGNOSTICS_COLUMNS = ("det", "logdet", "action_distance", "reward_grad_norm", "diversity_grad_norm")
DIAGNOSTICS_METRICS = {  # PDO: the last phase's det, distance and objective norm; no reward term
    "pendulum-pdo-s0": _diagnostic_rows(STEPS, det=["", 0.2, 0.3], logdet=["", -1.6, -1.2],
                                        action_distance=["", 0.1, 0.4], diversity_grad_norm=["", 1.0, 3.0]),
    "pendulum-pdo-s1": _diagnostic_rows(STEPS, det=["", 0.4, 0.5], logdet=["", -0.9, -0.7],
                                        action_distance=["", 0.3, 0.6], diversity_grad_norm=["", 2.0, 5.0]),
    # a bandit method whose term vanishes: det at the bound, the joint norm 1e-3 and 1e-4 of PPO's
    "pendulum-dse-ucb-s0": _diagnostic_rows(STEPS, det=[5e-8, 5e-8, 6e-8], logdet=[-16.8, -16.8, -16.6],
                                            action_distance=[0.01, 0.01, 0.02], reward_grad_norm=[2.0, 4.0, 0.0],
                                            diversity_grad_norm=[2e-3, 4e-4, 0.0]),
    "pendulum-dse-ucb-s1": _diagnostic_rows(STEPS, det=[5e-8, 5e-8, 5e-8], logdet=[-16.8, -16.8, -16.8],
                                            action_distance=[0.01, 0.02, 0.03], reward_grad_norm=[1.0, "", 1.0],
                                            diversity_grad_norm=[1e-3, 1e-3, 3e-3]),
}


def test_the_diagnostic_ratio_is_the_mean_of_the_rows_with_both_norms():
    from pdo.reports.dynamics import grad_ratio

    # rows 1 and 2: 2e-3 / 2 and 4e-4 / 4; row 3 has reward 0, row 4 no diversity norm: left out
    rows = _diagnostic_rows([0, 1, 2, 3], reward_grad_norm=[2.0, 4.0, 0.0, 1.0],
                            diversity_grad_norm=[2e-3, 4e-4, 5.0, ""])
    assert grad_ratio(rows) == pytest.approx((1e-3 + 1e-4) / 2)
    assert math.isnan(grad_ratio(_diagnostic_rows([0], diversity_grad_norm=[1.0])))  # PDO: no reward term


def test_the_dynamics_figure_draws_the_diversity_terms_diagnostics(tmp_path):
    from pdo.records.runlog import RunLog
    from pdo.reports.dynamics import dynamics_panels
    from pdo.reports.folder import Context, read_experiment

    out = tmp_path / "fab"
    _fabricate(out, DIAGNOSTICS_SPEC, {name: {"stats": _stats(0.0, 3, 0.0, 0.0)} for name in DIAGNOSTICS_METRICS})
    for name, rows in DIAGNOSTICS_METRICS.items():
        log = RunLog(out / "runs" / name / "metrics.csv", ("elapsed_s", "min_learner_steps", *DIAGNOSTICS_COLUMNS))
        for row in rows:
            log.write({"elapsed_s": 0, **row})
        log.close()
    # pdo: phases that admitted 3 + 1 and 2 of their agents. Seed 0's exploits.csv predates the origin column: a
    # submitted agent (l0-0) and one no learner submitted (d0-a), a phase's. Seed 1's names the origin, which
    # counts even for an agent whose learner's folder is elsewhere (r-other, another host's)
    for name, admitted, taken in (("pendulum-pdo-s0", [3, 1], ["l0-0", "d0-a"]),
                                  ("pendulum-pdo-s1", [2], ["d0-a,diversity", "r-other,reward", "l0-0,reward"])):
        run = out / "runs" / name
        phases = RunLog(run / "diversifier" / "phases.csv", ("phase", "round", "agents", "inserted"))
        for k, inserted in enumerate(admitted):
            phases.write({"phase": k, "round": k + 3, "agents": 3, "inserted": inserted})
        phases.close()
        (run / "learners" / "0").mkdir(parents=True)
        (run / "learners" / "0" / "submissions.csv").write_text("id,env_steps,fitness,inserted,cell\nl0-0,0,1.0,1,\n")
        header = "time,env_steps,elite,origin\n" if "," in taken[0] else "time,env_steps,elite\n"
        lines = "".join(f"0,{k},{e}\n" for k, e in enumerate(taken))
        (run / "learners" / "0" / "exploits.csv").write_text(header + lines)
    the_plan, infos = read_experiment(out)
    panels, rows = dynamics_panels(Context(the_plan, infos, out, out), "pendulum")
    table = {row[0]: row for row in rows}
    assert table["pdo"][5] == "3.0 ± 1.4" and table["pdo"][7] == "1.0 ± 0.0"  # admitted 4 and 2; taken 1 and 1
    assert table["dse-ucb"][5] == "–" and table["dse-ucb"][7] == "0.0 ± 0.0"  # no phase; no exploit file
    by_title = {p.title: p for p in panels}
    det = {line.label: line for line in by_title["det(beta K + (1 - beta) I)"].lines}
    assert det["pdo"].x.tolist() == [128, 256] and det["pdo"].y.tolist() == pytest.approx([0.3, 0.4])
    assert det["dse-ucb"].y.tolist() == pytest.approx([5e-8, 5e-8, 5.5e-8])
    distance = {line.label: line for line in by_title["mean pairwise action distance"].lines}
    assert distance["pdo"].y.tolist() == pytest.approx([0.2, 0.5])
    assert {line.label: line.y.tolist() for line in by_title["log det"].lines}["pdo"] == pytest.approx([-1.25, -0.95])
    norms = by_title["gradient norm: diversity (solid), reward (dashed)"]
    assert norms.yscale == "log"
    lines = {line.label: line for line in norms.lines}
    assert set(lines) == {"pdo diversity", "dse-ucb diversity", "dse-ucb reward"}  # PDO's phase has no reward term
    assert lines["dse-ucb reward"].dashed and not lines["dse-ucb diversity"].dashed
    # seed 1's row at 128 has no reward norm: its 1.0 at 0 holds; seed 0's 4.0 -> mean 2.5
    assert lines["dse-ucb reward"].y.tolist() == pytest.approx([1.5, 2.5, 0.5])
    # pdo: det run means 0.25 and 0.45, last distances 0.4 and 0.6, no reward term so no ratio
    assert table["pdo"][9:] == ["0.35 ± 0.14", "0.500 ± 0.141", "–"]
    # dse-ucb: det run means 5.33e-8 and 5e-8; ratios s0 (1e-3 + 1e-4) / 2 = 5.5e-4 (reward 0 left out),
    # s1 (1e-3 + 3e-3) / 2 = 2e-3 (the row without a reward norm left out): 1.275e-3 ± 1.03e-3
    assert table["dse-ucb"][9:] == ["5.2e-08 ± 2.4e-09", "0.025 ± 0.007", "0.0013 ± 0.001"]

    assert report.main([str(out), *FAST]) == 0
    text = (out / "report.md").read_text()
    assert "| diversity / reward gradient (run mean) |" in text
    assert (out / "figures" / "dynamics-pendulum.png").stat().st_size > 1000



VARIANT_SPEC = {**ABLATION_SPEC, "name": "fab-variant",
                "methods": [*ABLATION_SPEC["methods"],
                            {"name": "pdo-e20-pooled", "config": "pdo-pendulum.yaml", "value": 20,
                             "set": ["diversity.normalization=pooled", "diversity.objective=logdet"]}]}
VARIANT_RUNS = {**ABLATION_RUNS,  # min fitness far above the series: it would turn seed 0's slope around
                "dogfight-pdo-e20-pooled-s0": {"stats": _stats(0.0, 9, 0.0, 0.0, min_fitness=50.0), "metrics": METRICS},
                "dogfight-pdo-e20-pooled-s1": {"stats": _stats(0.0, 9, 0.0, 0.0, min_fitness=50.0), "metrics": METRICS}}


def test_an_ablation_variant_at_a_shared_value_is_tabled_but_kept_out_of_the_slope(tmp_path):
    """Issue 25's ablation runs 20 epochs with two objectives: the second is not another point of the series."""
    out = tmp_path / "fab"
    _fabricate(out, VARIANT_SPEC, VARIANT_RUNS)
    assert report.main([str(out), "--no-trajectories", *FAST]) == 0
    text = (out / "report.md").read_text()
    assert _table_row(text, "pdo-e20-pooled (20)")[:3] == ["2", "0.0 ± 0.0", "50.0 ± 0.0"]
    # the same slope as without the variant: it is not averaged into the value 20's point
    assert ("min fitness falls with diversity epochs (least-squares slope of that sign) in 1 of 2 seeds (not in "
            "seed 1); slope of the means over seeds: -0.227") in text
    assert "the slope is over pbt, pdo-e5, pdo-e20; pdo-e20-pooled share a value" in text
