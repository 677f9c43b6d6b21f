"""A run's learners and diversifier write TensorBoard scalars: the learners' keyed by their env
steps (losses, entropy, KL, gradient norms of the loss terms, mean log std, steps per second,
evaluation return), the diversifier's log-determinants keyed by the round each phase answers.
Checked against the run's own CSV files."""

import math
from pathlib import Path

import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

import pdo
from pdo.records.runlog import read_rows

SMOKE = Path(__file__).resolve().parents[1] / "configs" / "smoke" / "pdo-pendulum.yaml"


def _scalars(directory: Path) -> dict[str, list[tuple[int, float]]]:
    events = EventAccumulator(str(directory), size_guidance={"scalars": 0})
    events.Reload()
    return {tag: [(e.step, e.value) for e in events.Scalars(tag)] for tag in events.Tags()["scalars"]}


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    directory = tmp_path_factory.mktemp("tb") / "run"
    pdo.run(SMOKE, mode="serial", run_dir=directory,
            overrides=["logging.tensorboard=true", "budget.env_steps_per_learner=384", "exploitation.start_steps=128"])
    return directory


def test_learner_scalars_are_keyed_by_env_steps(run):
    for index in (0, 1):
        scalars = _scalars(run / "learners" / str(index) / "tb")
        for tag in ("learner/policy_loss", "learner/value_loss", "learner/entropy", "learner/approx_kl",
                    "learner/fps", "learner/eval_return"):
            assert tag in scalars, (tag, sorted(scalars))
        steps = [step for step, _ in scalars["learner/value_loss"]]
        assert steps == [128, 256, 384]  # one point per policy iteration of 2 envs x 64 steps
        submitted = sorted((int(r["env_steps"]), float(r["fitness"]))
                           for r in read_rows(run / "learners" / str(index) / "submissions.csv"))
        evaluated = sorted(scalars["learner/eval_return"])
        # every evaluation, at its own env steps (the event file holds float32)
        assert [s for s, _ in evaluated] == [s for s, _ in submitted]
        assert [v for _, v in evaluated] == pytest.approx([v for _, v in submitted], abs=1e-2)


def test_learner_log_std_and_gradient_norms_each_iteration(run):
    """Every policy iteration logs the policy's mean log std and the gradient norm of each PPO loss
    term (finite); progress.csv has the log std of each iteration, submissions.csv that of each
    submitted agent."""
    for index in (0, 1):
        directory = run / "learners" / str(index)
        scalars = _scalars(directory / "tb")
        for tag in ("learner/log_std", "learner/grad_norm_policy", "learner/grad_norm_value",
                    "learner/grad_norm_entropy"):
            assert [step for step, _ in scalars.get(tag, [])] == [128, 256, 384], (tag, sorted(scalars))
            assert all(math.isfinite(value) for _, value in scalars[tag]), (tag, scalars[tag])
        assert all(value > 0 for _, value in scalars["learner/grad_norm_policy"])
        progress = read_rows(directory / "progress.csv")
        assert [float(r["log_std"]) for r in progress] == pytest.approx(
            [value for _, value in scalars["learner/log_std"]], abs=1e-6)
        submitted = read_rows(directory / "submissions.csv")
        assert submitted and all(math.isfinite(float(r["log_std"])) for r in submitted)


def test_diversifier_log_dets_are_keyed_by_round(run):
    phases = read_rows(run / "diversifier" / "phases.csv")
    assert phases
    scalars = _scalars(run / "diversifier" / "tb")
    expected = [(int(p["round"]), float(p["logdet_after"]) - float(p["logdet_before"])) for p in phases]
    gains = scalars["diversifier/logdet_gain"]
    assert [step for step, _ in gains] == [r for r, _ in expected]
    assert [v for _, v in gains] == pytest.approx([g for _, g in expected], abs=1e-4)
