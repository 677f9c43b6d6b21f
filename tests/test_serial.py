"""Serial mode: one process, the same roles, the paper's rhythm, and the same archive every time."""

import json
from pathlib import Path

import numpy as np
import pytest

import pdo
from pdo.records.provenance import source_revision
from pdo.records.runlog import read_rows

ROOT = Path(__file__).resolve().parents[1]
HOPPER = ROOT / "configs" / "smoke" / "pdo-hopper-grid.toml"
PENDULUM = ROOT / "configs" / "smoke" / "pdo-pendulum.yaml"
# 3 iterations; exploitation and diversity from round 2 on, so that every part of Algorithm 1 runs
RHYTHM = ["exploitation.start_steps=128", "budget.env_steps_per_learner=384", "env.eval_episodes=1"]


def _elites(run_dir: Path) -> dict:
    archive = pdo.load_run(run_dir).archive
    return {e.id: (e.fitness, e.descriptor, e.origin, e.agent["state"]) for e in archive}


def test_serial_mode_gives_a_bit_identical_archive_twice(tmp_path):
    first = pdo.run(HOPPER, mode="serial", overrides=RHYTHM, run_dir=tmp_path / "a")
    second = pdo.run(HOPPER, mode="serial", overrides=RHYTHM, run_dir=tmp_path / "b")
    assert first.exploitations > 0 and first.diversity_phases > 0  # every part ran
    a, b = _elites(tmp_path / "a"), _elites(tmp_path / "b")
    assert len(a) > 2 and sorted(a) == sorted(b)
    for elite_id, (fitness, descriptor, origin, state) in a.items():
        other = b[elite_id]
        assert (fitness, descriptor, origin) == other[:3], elite_id
        assert state.keys() == other[3].keys()
        for name, array in state.items():
            assert array.dtype == other[3][name].dtype and np.array_equal(array, other[3][name]), (elite_id, name)
    for key in ("rounds", "exploitations", "diversity_phases_due", "diversity_phases", "learner_env_steps"):
        assert getattr(first, key) == getattr(second, key)
    assert first.stats.qd_score == second.stats.qd_score


def test_serial_mode_follows_the_public_codes_rhythm(tmp_path):
    """1024 steps of 2 x 64 per iteration, an evaluation each: round 1 before training, then one
    per iteration; the last (at the budget) ends the run without a round. From the start on
    (256 steps: round 3), one exploitation and one diversity phase per round."""
    summary = pdo.run(PENDULUM, mode="serial", run_dir=tmp_path)
    rounds = read_rows(tmp_path / "rounds.csv")
    assert [int(r["round"]) for r in rounds] == list(range(1, 9))
    assert [r["started"] for r in rounds] == ["0", "0"] + ["1"] * 6
    assert [int(r["env_steps"]) for r in rounds] == [0, 128, 256, 384, 512, 640, 768, 896]
    assert all(r["exploit_learner"] in ("0", "1") and r["exploit_elite"] for r in rounds[2:])
    phases = read_rows(tmp_path / "diversifier" / "phases.csv")
    assert [int(p["round"]) for p in phases] == list(range(3, 9))
    assert all(p["rounds_skipped"] == "0" for p in phases)  # nothing runs beside a phase here
    exploits = [e for e in read_rows(tmp_path / "events.csv") if e["event"] == "exploit"]
    assert [e["detail"].split(":")[0] for e in exploits] == [f"round {n}" for n in range(3, 9)]
    assert (summary.rounds, summary.exploitations, summary.diversity_phases) == (8, 6, 6)
    assert summary.learner_env_steps == [1024, 1024]
    # each exploitation names the phase its elite came from: a reward agent is one a learner submitted
    submitted = {r["id"] for i in range(2) for r in read_rows(tmp_path / "learners" / str(i) / "submissions.csv")}
    taken = [r for i in range(2) for r in read_rows(tmp_path / "learners" / str(i) / "exploits.csv")]
    assert len(taken) == 6 and {r["origin"] for r in taken} <= {"reward", "diversity"}
    assert all((r["origin"] == "reward") == (r["elite"] in submitted) for r in taken)
    assert pdo.load_run(tmp_path).summary == summary


@pytest.mark.long  # 17 s: in `pytest -m long` (CI runs it); tests/test_methods_e2e.py runs processes mode by default
def test_serial_and_process_modes_give_archives_of_the_same_kind_and_size(tmp_path, free_port):
    """A priority archive of 4 fills in both modes (2 learners x 3 evaluations), whatever
    the timing."""
    overrides = ["archive={kind: priority, capacity: 4}", "budget.env_steps_per_learner=256",
                 f"zenoh.listen=[tcp/127.0.0.1:{free_port}]"]
    serial = pdo.run(PENDULUM, mode="serial", overrides=overrides, run_dir=tmp_path / "serial")
    processes = pdo.run(PENDULUM, mode="processes", overrides=overrides, run_dir=tmp_path / "processes")
    assert serial.mode == "serial" and processes.mode == "processes"
    assert serial.stats.kind == processes.stats.kind == "priority"
    assert serial.stats.num_elites == processes.stats.num_elites == 4
    assert serial.stats.num_submissions > 4 and processes.stats.num_submissions > 4
    # both runners record the source they ran from (this checkout's commit, "" outside git)
    assert serial.source_revision == processes.source_revision == source_revision()
    assert len(pdo.load_run(tmp_path / "serial").archive) == len(pdo.load_run(tmp_path / "processes").archive) == 4


def test_the_summary_names_its_paths_from_where_the_run_started(tmp_path, monkeypatch):
    """Issue 28: summary.json held this machine's absolute paths; now relative to where the user stood."""
    monkeypatch.chdir(tmp_path)
    summary = pdo.run(PENDULUM, mode="serial", run_dir=tmp_path / "run",
                      overrides=["budget.env_steps_per_learner=128"])
    saved = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert saved["run_dir"] == "run"
    assert sorted(saved["figures"]) == ["run/archive.png", "run/metrics.png"]
    assert pdo.load_run(saved["run_dir"]).summary == summary
