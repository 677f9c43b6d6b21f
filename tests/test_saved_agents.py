"""Saved agents from the command line: ``pdo archive`` on a finished run's files (the JSON the live
archive gives), ``pdo archive export`` as safetensors, and ``pdo evaluate`` reproducing the archive's
fitness, filming a MuJoCo episode and recording a dogfight for Tacview."""

import json
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import imageio.v2 as imageio
import pytest

import pdo
from pdo.agent.safetensors_io import load_agent
from pdo.archive_service.service import ArchiveService
from pdo.cli import app as cli
from pdo.config import ZenohConfig
from pdo.config.loader import load_config
from pdo.learner.factory import make_learner
from pdo.learner.state import learner_state, save_checkpoint
from pdo.wire.protocol import ArchiveStatsReply, EliteListing
from pdo.wire.transport import ZenohBus, open_router

ROOT = Path(__file__).resolve().parents[1]
PENDULUM = ROOT / "configs" / "smoke" / "pdo-pendulum.yaml"
# 3 evaluations per learner; exploitation and a diversity phase from round 2 on, so that the archive
# holds reward and diversity elites
SMALL = ["exploitation.start_steps=128", "budget.env_steps_per_learner=256"]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("saved") / "run"
    summary = pdo.run(PENDULUM, mode="serial", run_dir=run_dir, overrides=SMALL)
    return run_dir, summary


def _json(capsys, *argv: str) -> dict:
    assert cli.main(list(argv)) == 0
    return json.loads(capsys.readouterr().out)


def _without_time(data: dict) -> dict:
    return {k: v for k, v in data.items() if k != "time"}


# ---------------------------------------------------------------------- pdo archive, offline


def test_offline_stats_are_what_the_live_archive_reported(run, capsys):
    run_dir, summary = run
    stats = _json(capsys, "archive", "stats", "--run-dir", str(run_dir))
    ArchiveStatsReply.model_validate({k: v for k, v in stats.items() if k != "type"})  # the reply's own schema
    live = {"type": "archive_stats", **summary.stats.model_dump(mode="json")}  # the archive's last reply in the run
    assert _without_time(stats) == _without_time(live)
    assert stats["num_elites"] > 2 and stats["num_submissions"] >= 6  # 2 learners x 3 evaluations, + diversity
    # the QD-score's two offsets, each under its own key, recomputed from the elites' fitness
    fitness = [e["fitness"] for e in _json(capsys, "archive", "elites", "--run-dir", str(run_dir))["elites"]]
    assert stats["qd_score"] == pytest.approx(sum(f - stats["qd_offset"] for f in fitness))
    assert stats["qd_score_min"] == pytest.approx(sum(f - min(fitness) for f in fitness)) and stats["qd_score_min"] > 0


def _serve_live(run_dir: Path, endpoint: str, stop: threading.Event):
    """The archive service over a real Zenoh router, answering from a copy of the run's archive."""
    config = load_config(run_dir / "config.yaml")
    bus = ZenohBus(open_router(ZenohConfig(listen=[endpoint])))
    service = ArchiveService(config, run_dir, bus, lock_wait_s=0.0)

    def serve():
        while not stop.is_set():
            service.poll(timeout=0.05)
        service.close()
        bus.close()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    return config, thread


def test_offline_and_live_archive_commands_agree(run, capsys, tmp_path, free_port):
    run_dir, _ = run
    offline = {what: _json(capsys, "archive", what, "--run-dir", str(run_dir)) for what in ("stats", "elites")}
    assert cli.main(["archive", "export", str(tmp_path / "offline"), "--run-dir", str(run_dir)]) == 0
    assert capsys.readouterr().out.startswith(f"exported {len(offline['elites']['elites'])} elites to ")
    live_dir = tmp_path / "live-run"
    shutil.copytree(run_dir, live_dir)  # the service takes the archive's lock and journal
    endpoint, stop = f"tcp/127.0.0.1:{free_port}", threading.Event()
    config, thread = _serve_live(live_dir, endpoint, stop)
    try:
        time.sleep(0.3)
        live = {what: _json(capsys, "archive", what, "--connect", endpoint, "--run-id", config.run_id)
                for what in ("stats", "elites")}
        assert cli.main(["archive", "export", str(tmp_path / "live"), "--connect", endpoint, "--run-id",
                         config.run_id, "--run-dir", str(live_dir)]) == 0
        capsys.readouterr()
    finally:
        stop.set()
        thread.join(10)
    assert _without_time(offline["stats"]) == _without_time(live["stats"])
    assert live["stats"]["qd_score_min"] == offline["stats"]["qd_score_min"] is not None  # live too
    assert offline["elites"] == live["elites"]
    EliteListing.model_validate({k: v for k, v in offline["elites"].items() if k != "type"})
    names = sorted(p.name for p in (tmp_path / "offline").iterdir())
    assert names == sorted(p.name for p in (tmp_path / "live").iterdir())
    assert names == sorted(["elites.json", *(f"{e['id']}.safetensors" for e in offline["elites"]["elites"])])
    assert json.loads((tmp_path / "live" / "elites.json").read_text()) == offline["elites"]
    for elite in offline["elites"]["elites"]:
        a, b = (load_agent(tmp_path / side / f"{elite['id']}.safetensors") for side in ("offline", "live"))
        assert a.kind == b.kind == "elite" and a.info == b.info == elite
        assert a.metadata == b.metadata and a.config_yaml is not None  # the run's config in both
        assert a.state.keys() == b.state.keys()
        assert all((a.state[k] == b.state[k]).all() and a.state[k].dtype == b.state[k].dtype for k in a.state)


@pytest.mark.parametrize(("argv", "message"), [
    (["archive", "stats"], "give --connect ENDPOINT (a running run) or --run-dir RUN_DIR"),
    (["archive", "elites", "--run-dir", "RUN", "--run-id", "x"], "--run-id only with --connect"),
    (["archive", "stats", "--run-dir", "NOWHERE"], "is not a run directory (no config.yaml)"),
])
def test_archive_without_a_run_to_read_is_one_clear_error(run, argv, message, usage_error):
    argv = [str(run[0]) if a == "RUN" else a for a in argv]
    assert message in usage_error(cli.main, argv)


# ---------------------------------------------------------------------- pdo evaluate


def test_evaluate_reproduces_every_elites_fitness_from_its_exported_file(run, capsys, tmp_path):
    """The learners and the diversifier evaluate on the run's eval seeds (config.seed_for("eval"),
    episode k seeded seed + k) for env.eval_episodes: pdo evaluate's defaults."""
    run_dir, summary = run
    config = load_config(run_dir / "config.yaml")
    best = _json(capsys, "evaluate", str(run_dir), "--elite", "best", "--json")
    assert best["fitness"] == summary.stats.max_fitness == best["stored"]["fitness"]
    assert best["seed"] == config.seed_for("eval") and best["episodes"] == config.env.eval_episodes
    assert cli.main(["archive", "export", str(tmp_path), "--run-dir", str(run_dir)]) == 0
    capsys.readouterr()
    elites = json.loads((tmp_path / "elites.json").read_text())["elites"]
    assert {e["origin"] for e in elites} == {"reward", "diversity"}
    for elite in elites:
        result = _json(capsys, "evaluate", str(tmp_path / f"{elite['id']}.safetensors"), "--json")
        assert result["config"] == "embedded in the file"
        assert (result["fitness"], result["descriptor"]) == (elite["fitness"], elite["descriptor"]), elite["id"]
    # the seeds matter: other episodes give another return
    other = _json(capsys, "evaluate", str(run_dir), "--json", "--seed", str(config.seed_for("eval") + 1))
    assert other["fitness"] != best["fitness"]


def test_evaluate_a_learner_checkpoint_and_an_elite_by_cell(run, capsys):
    run_dir, _ = run
    checkpoint = run_dir / "learners" / "0" / "last.safetensors"
    result = _json(capsys, "evaluate", str(checkpoint), "--json", "--episodes", "3")
    assert result["agent"].endswith("(checkpoint)") and result["episodes"] == len(result["lengths"]) == 3
    stored = load_agent(checkpoint).info  # the evaluation the learner checkpointed after
    assert stored["step"] == 256 and stored["learner"] == 0
    assert _json(capsys, "evaluate", str(checkpoint), "--json")["fitness"] == stored["fitness"]
    elite_id = pdo.load_run(run_dir).archive.top(3)[-1].id  # not the best
    listing = _json(capsys, "archive", "elites", "--run-dir", str(run_dir))["elites"]
    cell = next(e["cell"] for e in listing if e["id"] == elite_id)
    by_cell = _json(capsys, "evaluate", str(run_dir), "--elite", str(cell), "--json")
    assert by_cell["stored"]["id"] == elite_id
    assert cli.main(["evaluate", str(run_dir), "--elite", elite_id]) == 0
    text = capsys.readouterr().out
    assert f"elite {elite_id}" in text and "mean return" in text and "stored fitness" in text


@pytest.mark.parametrize(("argv", "message"), [
    (["RUN", "--elite", "nobody"], "no elite 'nobody': give best, an elite id or a cell of the 40 grid"),
    (["RUN", "--elite", "39,1"], "no elite '39,1'"),
    (["RUN/config.yaml"], "not a PDO agent file"),
    (["RUN/learners/0/last.safetensors", "--elite", "best"], "--elite picks an elite of a run directory"),
])
def test_evaluate_refuses_what_it_cannot_evaluate(run, argv, message, usage_error):
    argv = [a.replace("RUN", str(run[0])) for a in argv]
    assert message in usage_error(cli.main, ["evaluate", *argv])


def _pdo(*argv: str, **env: str) -> subprocess.CompletedProcess:
    """A fresh process: MuJoCo picks its GL backend when first imported."""
    environ = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "PYOPENGL_PLATFORM")}
    return subprocess.run([sys.executable, "-m", "pdo.cli", *argv], capture_output=True, text=True,
                          timeout=300, env=environ | env, cwd=ROOT)


@pytest.fixture(scope="module")
def hopper_checkpoint(tmp_path_factory):
    config = load_config(ROOT / "configs" / "smoke" / "pdo-hopper-grid.toml", ["env.num_envs=1"])
    learner = make_learner(config, config.seed_for("learner", 0))
    path = tmp_path_factory.mktemp("hopper") / "hopper.safetensors"
    save_checkpoint(learner_state(learner), path, config)
    learner.close()
    return path


# small frames and short episodes: the offscreen renderer may be software (llvmpipe) on a busy CPU
TINY_EPISODES = "env.eval_kwargs={width: 64, height: 48, max_episode_steps: 8}"


def test_video_films_every_step_of_the_episodes(hopper_checkpoint, tmp_path):
    out = tmp_path / "hopper.mp4"
    result = _pdo("evaluate", str(hopper_checkpoint), "--episodes", "2", "--video", str(out), "--json",
                  "--set", TINY_EPISODES)
    if result.returncode != 0 and "needs an OpenGL backend" in result.stderr:
        pytest.skip(f"no OpenGL backend here: {result.stderr.strip()}")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert data["lengths"] == [8, 8] and data["video_frames"] == 2 * (8 + 1)  # each reset and each step
    with imageio.get_reader(str(out)) as reader:  # no list(reader): its length is unknown (inf) to ffmpeg
        frames = [frame for frame in reader]
    assert len(frames) == data["video_frames"] and frames[0].shape == (48, 64, 3)


def test_video_without_a_gl_backend_is_one_line_naming_the_fix(hopper_checkpoint, tmp_path):
    result = _pdo("evaluate", str(hopper_checkpoint), "--episodes", "1", "--video", str(tmp_path / "x.mp4"),
                  MUJOCO_GL="no-such-backend")
    assert result.returncode != 0 and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert "MUJOCO_GL=egl" in result.stderr and "MUJOCO_GL=osmesa" in result.stderr
    assert not (tmp_path / "x.mp4").exists()


def test_acmi_records_each_dogfight_episode(tmp_path, capsys, hopper_checkpoint, usage_error):
    config = load_config(ROOT / "configs" / "dogfight" / "ppo.yaml", ["env.num_envs=1"])
    learner = make_learner(config, 0)  # untrained: its state is a valid agent of the run all the same
    save_checkpoint(learner_state(learner), tmp_path / "last.safetensors", config)
    learner.close()
    out = tmp_path / "fight.acmi"
    result = _json(capsys, "evaluate", str(tmp_path / "last.safetensors"), "--episodes", "2", "--acmi", str(out),
                   "--set", "env.eval_kwargs.max_steps=12", "--json")
    assert result["lengths"] == [12, 12] and result["acmi"] == [str(out), str(tmp_path / "fight-2.acmi")]
    for path in result["acmi"]:
        lines = Path(path).read_text().splitlines()
        assert lines[0] == "FileType=text/acmi/tacview"
        assert sum(line.startswith("#") for line in lines) == 12 + 1  # the start and every decision step
        assert sum(line.startswith("101,T=") for line in lines) == 13  # red, each frame
    assert "--acmi records dogfight episodes" in usage_error(
        cli.main, ["evaluate", str(hopper_checkpoint), "--acmi", str(tmp_path / "hopper.acmi")])


def test_a_files_own_config_imports_nothing_unless_trusted(run, capsys, tmp_path, usage_error):
    """An agent file from elsewhere whose embedded config names modules to import is refused; the
    user's --trust-config or --config lets it run."""
    from pdo.agent.safetensors_io import save_agent

    run_dir, _ = run
    config = load_config(run_dir / "config.yaml")
    sneaky = config.model_copy(update={"env": config.env.model_copy(update={"packages": ["json"]})})
    agent = load_agent(next(run_dir.glob("learners/0/last.safetensors")))
    path = save_agent(tmp_path / "elsewhere.safetensors", agent.state, "elite", sneaky)
    assert "imports json; pass --trust-config" in usage_error(cli.main, ["evaluate", str(path), "--episodes", "1"])
    assert _json(capsys, "evaluate", str(path), "--episodes", "1", "--trust-config", "--json")["episodes"] == 1
    own = tmp_path / "own.yaml"
    own.write_text((run_dir / "config.yaml").read_text())
    assert _json(capsys, "evaluate", str(path), "--episodes", "1", "--config", str(own), "--json")["episodes"] == 1
