"""The experiment matrix (pure) and ``pdo-experiment`` end to end: runs, an interruption, a resume
that repeats no finished run, and specs refused before anything starts."""

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pdo.config.loader import ConfigError
from pdo.experiments.spec import ExperimentSpec, Plan, core_sets, jobs_for, load_spec, plan, run_state
from pdo.records.summary import Summary

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke"


def _spec(**fields) -> ExperimentSpec:
    data = {"name": "t", "tasks": ["pendulum"], "seeds": [0, 1],
            "methods": [{"name": "pbt", "config": "pbt-pendulum.yaml"}, {"name": "pdo", "config": "pdo-pendulum.yaml",
                                                                       "set": ["diversity.epochs=3"]}],
            "set": ["budget.env_steps_per_learner=256"]}
    return ExperimentSpec.model_validate(data | fields)


def test_the_matrix_names_every_run_and_applies_overrides_in_order():
    runs = plan(_spec(), SMOKE).runs
    assert [r.name for r in runs] == ["pendulum-pbt-s0", "pendulum-pdo-s0", "pendulum-pbt-s1", "pendulum-pdo-s1"]
    pdo_s1 = runs[3]
    assert pdo_s1.overrides == ("budget.env_steps_per_learner=256", "diversity.epochs=3", "seed=1",
                                "run_id=pendulum-pdo-s1")
    config = pdo_s1.resolve()
    assert (config.seed, config.run_id, config.diversity.epochs, config.budget.env_steps_per_learner) == (
        1, "pendulum-pdo-s1", 3, 256)
    assert runs[0].resolve().diversity.enabled is False  # pbt's own config, untouched by pdo's override


def test_task_placeholders_pick_a_config_per_task():
    spec = ExperimentSpec.model_validate({"name": "m", "tasks": ["hopper", "walker2d"], "seeds": [0],
                                          "methods": [{"name": "pdo", "config": "../mujoco/{task}-pdo.yaml"}]})
    runs = plan(spec, SMOKE).runs
    assert [(r.name, Path(r.config).name) for r in runs] == [("hopper-pdo-s0", "hopper-pdo.yaml"),
                                                              ("walker2d-pdo-s0", "walker2d-pdo.yaml")]
    assert runs[1].resolve().env.id == "Walker2d-v5"


def test_the_plan_round_trips_through_its_file():
    the_plan = plan(_spec(), SMOKE)
    assert Plan.from_json(the_plan.to_json()) == the_plan


@pytest.mark.parametrize(("fields", "message"), [
    ({"methods": [{"name": "x", "config": "missing.yaml"}]}, "no config file"),
    ({"set": ["budget.env_steps_per_learner=-1"]}, "run pendulum-pbt-s0"),
    ({"set": ["nosuchsection.field=1"]}, "nosuchsection"),
    ({"set": ["env.id=NoSuchEnv-v0"]}, "run pendulum-pbt-s0: env.id 'NoSuchEnv-v0' is not registered"),
    ({"set": ["env.packages=[no_such_package_here]"]}, "cannot import 'no_such_package_here'"),
    ({"mode": "serial", "methods": [{"name": "dvd", "config": "dvd-pendulum.yaml"}]}, "needs mode processes"),
])
def test_bad_cells_are_refused_by_name(fields, message):
    with pytest.raises(ConfigError, match=message):
        plan(_spec(**fields), SMOKE)


@pytest.mark.parametrize("fields", [
    {"seeds": [0, 0]}, {"seeds": []}, {"tasks": ["a/b"]}, {"name": "has space"},
    {"methods": [{"name": "a", "config": "x.yaml"}, {"name": "a", "config": "y.yaml"}]},
    {"report": "ablation"},  # an ablation's entries need their x values
])
def test_bad_specs_do_not_validate(fields):
    with pytest.raises(ValueError):
        _spec(**fields)


def test_load_spec_names_the_file_and_field(tmp_path):
    path = tmp_path / "e.yaml"
    path.write_text("name: e\ntasks: [t]\nseeds: [0]\nmethods: []\n")
    with pytest.raises(ConfigError, match=r"(?s)e\.yaml.*methods"):
        load_spec(path)


def test_jobs_and_core_slices():
    assert jobs_for(cores=2, cores_per_run=5, runs=18) == 1  # a population of 5 on 2 cores: one at a time
    assert jobs_for(cores=16, cores_per_run=5, runs=18) == 3
    assert jobs_for(cores=16, cores_per_run=1, runs=4) == 4  # never more than there are runs
    assert core_sets(list(range(5)), 2) == [[0, 1, 2], [3, 4]]
    assert core_sets([0, 1], 2) == [[0], [1]]
    assert core_sets([0, 1], 3) == [[0, 1]] * 3  # more jobs than cores: they share


def test_a_run_is_done_only_when_its_summary_says_every_learner_finished(tmp_path):
    assert run_state(tmp_path) == "pending"
    (tmp_path / "config.yaml").write_text("{}")
    assert run_state(tmp_path) == "partial"
    summary = Summary(run_id="r", method="pdo", mode="serial", run_dir=str(tmp_path), complete=False)
    summary.save(tmp_path)
    assert run_state(tmp_path) == "partial"  # stopped early
    summary.model_copy(update={"complete": True}).save(tmp_path)
    assert run_state(tmp_path) == "done"
    (tmp_path / "summary.json").write_text("{not json")
    assert run_state(tmp_path) == "partial"


# ---------------------------------------------------------------------- end to end


def _experiment(tmp_path: Path) -> Path:
    spec = tmp_path / "smoke.yaml"
    spec.write_text(f"""name: smoke
mode: serial
tasks: [pendulum]
seeds: [0, 1]
methods: [{{name: pdo, config: {SMOKE / 'pdo-pendulum.yaml'}}}]
set: [budget.env_steps_per_learner=256, "exploitation.start_steps=128"]
""")
    return spec


def _pdo_experiment(*args: str) -> list[str]:
    return [sys.executable, "-m", "pdo.experiments.runner", *args]


@pytest.mark.slow
@pytest.mark.long
def test_an_interrupted_experiment_resumes_without_repeating_finished_runs(tmp_path):
    spec, out = _experiment(tmp_path), tmp_path / "out"
    first = subprocess.Popen(_pdo_experiment(str(spec), "--out", str(out), "--jobs", "1"),
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    done, second_started = out / "runs" / "pendulum-pdo-s0" / "summary.json", out / "runs" / "pendulum-pdo-s1"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not ((second_started / "config.yaml").exists() and done.exists()):
        time.sleep(0.1)
    first.send_signal(signal.SIGINT)
    output, _ = first.communicate(timeout=90)
    assert first.returncode == 130, output
    assert "the same command resumes them" in output
    finished = done.stat().st_mtime_ns, done.read_text()
    status = json.loads((out / "status.json").read_text())
    assert status["pendulum-pdo-s0"]["state"] == "done" and status["pendulum-pdo-s1"]["state"] == "interrupted"

    second = subprocess.run(_pdo_experiment(str(spec), "--out", str(out), "--jobs", "1"), capture_output=True,
                            text=True, timeout=120)
    assert second.returncode == 0, second.stdout + second.stderr
    assert "2 runs, 1 already finished" in second.stdout
    assert (done.stat().st_mtime_ns, done.read_text()) == finished  # not run again
    for name in ("pendulum-pdo-s0", "pendulum-pdo-s1"):
        summary = Summary.load(out / "runs" / name)
        assert summary.complete and summary.learner_env_steps == [256, 256] and summary.run_id == name
    status = json.loads((out / "status.json").read_text())  # the history of both sessions
    assert status["pendulum-pdo-s0"]["attempts"] == 1 and status["pendulum-pdo-s0"]["exits"] == [0]
    assert status["pendulum-pdo-s1"]["state"] == "done" and status["pendulum-pdo-s1"]["attempts"] == 2


def test_a_bad_spec_starts_nothing(tmp_path):
    spec = tmp_path / "bad.yaml"
    spec.write_text(f"name: bad\ntasks: [t]\nseeds: [0]\nmethods: [{{name: a, config: {SMOKE / 'pdo-pendulum.yaml'}}}]"
                    "\nset: [population=0]\n")
    out = tmp_path / "out"
    result = subprocess.run(_pdo_experiment(str(spec), "--out", str(out)), capture_output=True, text=True, timeout=60)
    assert result.returncode != 0 and "run t-a-s0" in result.stderr and "population" in result.stderr
    assert not out.exists()


def test_a_folder_of_another_plan_is_refused(tmp_path):
    from pdo.experiments.runner import prepare

    spec, out = _experiment(tmp_path), tmp_path / "out"
    prepare(spec, out)
    prepare(spec, out)  # the same plan: resumes
    spec.write_text(spec.read_text().replace("seeds: [0, 1]", "seeds: [0, 2]"))
    with pytest.raises(ConfigError, match="holds another plan"):
        prepare(spec, out)
    assert [r.seed for r in Plan.read(out).runs] == [0, 1]  # the folder's plan is unchanged


def test_the_same_experiment_from_another_checkout_resumes(tmp_path):
    """A frozen worktree rebuilt at another path (a new machine) holds the same spec and configs: the
    plan's absolute config paths differ, the experiment does not."""
    from pdo.experiments.runner import prepare

    checkouts = []
    for name in ("checkout-a", "checkout-b"):
        folder = tmp_path / name / "experiments"
        folder.mkdir(parents=True)
        shutil.copy(SMOKE / "pdo-pendulum.yaml", folder / "pdo-pendulum.yaml")
        (folder / "smoke.yaml").write_text("name: smoke\nmode: serial\ntasks: [pendulum]\nseeds: [0]\n"
                                           "methods: [{name: pdo, config: pdo-pendulum.yaml}]\n")
        checkouts.append(folder / "smoke.yaml")
    out = tmp_path / "out"
    prepare(checkouts[0], out)
    prepare(checkouts[1], out)  # the same runs, configs elsewhere: resumes
    assert Plan.read(out).runs[0].config == str((checkouts[1].parent / "pdo-pendulum.yaml").resolve())
    (checkouts[1].parent / "pdo-pendulum.yaml").rename(checkouts[1].parent / "other.yaml")
    checkouts[1].write_text(checkouts[1].read_text().replace("pdo-pendulum.yaml", "other.yaml"))
    with pytest.raises(ConfigError, match="holds another plan"):
        prepare(checkouts[1], out)  # another config file: another experiment


EXPERIMENTS = ROOT / "configs" / "experiments"


@pytest.mark.parametrize(("name", "runs", "budget", "population"), [
    ("dogfight-table1", 30, 3_000_000, 5), ("dogfight-table1-small", 18, 61_440, 3),
    ("mujoco-curves", 120, 1_000_000, 5), ("mujoco-curves-small", 18, 81_920, 3),
    ("dogfight-ablation", 30, 3_000_000, 5), ("dogfight-ablation-small", 12, 102_400, 3),
    ("pendulum-rliable-smoke", 15, 4_096, 2), ("mujoco-hopper-medium", 18, 532_480, 3),
])
def test_every_experiment_file_plans_at_its_budget(name, runs, budget, population):
    the_plan = plan(load_spec(EXPERIMENTS / f"{name}.yaml"), EXPERIMENTS)
    assert len(the_plan.runs) == runs
    configs = [r.resolve() for r in the_plan.runs]
    assert {c.budget.env_steps_per_learner for c in configs} == {budget}
    assert {c.population for c in configs if c.method not in ("ppo", "ppg")} == {population}
    assert {r.seed for r in the_plan.runs} == set(the_plan.spec.seeds)
    if the_plan.spec.report == "ablation":
        for run, config in zip(the_plan.runs, configs, strict=True):  # each entry's x is what it runs
            assert run.value == (config.diversity.epochs if config.diversity.enabled else 0)


def test_a_torn_metrics_row_reads_as_blanks_in_the_live_table(tmp_path):
    from pdo.experiments.runner import _number, _tail

    (tmp_path / "metrics.csv").write_text("elapsed_s,min_learner_steps,max_fitness\n1.0,128,-5.0\n2.0,25")  # torn
    row = _tail(tmp_path)
    assert _number(row, "max_fitness") == "" and _number(row, "elapsed_s") == "2.0"
    assert _tail(tmp_path / "missing") == {}


def test_a_second_runner_on_the_same_folder_is_refused(tmp_path):
    from pdo.records.run_lock import RunLock

    spec, out = _experiment(tmp_path), tmp_path / "out"
    out.mkdir()
    held = RunLock(out / ".experiment.lock", "pdo experiment")
    try:
        result = subprocess.run(_pdo_experiment(str(spec), "--out", str(out)), capture_output=True, text=True,
                                timeout=60)
    finally:
        held.release()
    assert result.returncode != 0 and "pdo experiment:" in result.stderr
    assert not (out / "runs").exists()
