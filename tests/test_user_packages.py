"""Your own task: ``env.packages`` registers a user's env and descriptor in every process, and a
run naming a task that cannot be built is refused before anything starts.

The user's package is ``tests/data/userpkg_pdo_demo/pdo_demo_task``: put on ``sys.path`` here and on
``PYTHONPATH`` for the workers, as a user whose package is not installed would."""

import os
import signal
import sys
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

import pdo
from pdo.config import EnvConfig
from pdo.config.user_packages import TaskError, check_task
from pdo.envs.descriptors import get_descriptor
from pdo.records.runlog import read_rows

DEMO = Path(__file__).resolve().parent / "data" / "userpkg_pdo_demo"
REFERENCE = "pdo_demo_task.descriptors:final_position"


def task(output_dir: Path, **env) -> dict:
    """A run of the demo task small enough for seconds: 3 iterations of 2 x 16 steps, 16-step episodes."""
    env = {"id": "PdoDemo/Reach-v0", "packages": ["pdo_demo_task"], "num_envs": 2, "eval_episodes": 1,
           "descriptor": REFERENCE} | env
    return {
        "run_id": "userpkg", "seed": 1, "method": "pdo", "population": 2, "env": env,
        "learner": {"algo": "ppo", "eval_interval": 1,
                    "ppo": {"num_steps": 16, "minibatch_size": 16, "update_epochs": 1, "hidden_sizes": [8]}},
        "archive": {"kind": "grid", "dims": [50], "ranges": [[-0.5, 0.5]]},
        "diversity": {"epochs": 2, "states_per_batch": 16, "state_buffer_size": 64, "include_std": False},
        "exploitation": {"start_steps": 0},
        "budget": {"env_steps_per_learner": 96},
        "logging": {"output_dir": str(output_dir), "tensorboard": False, "progress": False},
    }


@pytest.fixture
def demo_importable(monkeypatch):
    """The demo package importable here and in every process this one starts (they inherit the env)."""
    monkeypatch.syspath_prepend(str(DEMO))
    paths = [str(DEMO), *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(paths))


@pytest.fixture
def nothing_starts(monkeypatch):
    """Either runner, if reached, fails the test: a refusal must come before it."""
    import pdo.coordinator.run
    import pdo.coordinator.serial

    def reached(*_args, **_kwargs):
        raise AssertionError("a runner started although the task should have been refused")

    monkeypatch.setattr(pdo.coordinator.run, "Coordinator", reached)
    monkeypatch.setattr(pdo.coordinator.serial, "run_serial", reached)


def forget_demo_task(monkeypatch) -> None:
    """As in a fresh process: the demo package not imported, its env not registered (put back afterwards)."""
    from gymnasium.envs.registration import registry

    for name in [m for m in sys.modules if m.split(".")[0] == "pdo_demo_task"]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.delitem(registry, "PdoDemo/Reach-v0", raising=False)


def test_a_descriptor_resolves_by_registered_name_or_by_import(demo_importable):
    import pdo_demo_task.descriptors

    function = pdo_demo_task.descriptors.final_position
    assert get_descriptor(REFERENCE) is function
    check_task(EnvConfig(id="PdoDemo/Reach-v0", packages=["pdo_demo_task"], descriptor="demo_final_position"))
    assert get_descriptor("demo_final_position") is function  # registered by the package's import


@pytest.mark.parametrize("descriptor", ["pdo_demo_task:", ":final_position", "a:b:c", "my pkg:f", "pkg.:f",
                                        "pkg:f()", "pkg:a.b", "pkg-x:f", ""])
def test_the_config_refuses_a_malformed_descriptor_reference_without_importing(descriptor):
    with pytest.raises(ValidationError, match="descriptor"):
        EnvConfig(descriptor=descriptor)


@pytest.mark.parametrize("package", ["my pkg", "", "a..b", "pkg-x", "pkg:f", ".rel"])
def test_the_config_refuses_a_package_that_is_not_a_module_name(package):
    with pytest.raises(ValidationError, match="not a module name"):
        EnvConfig(packages=[package])


REFUSALS = {
    "missing module": ({"packages": ["nopkg"]}, "env.packages: cannot import 'nopkg': No module named 'nopkg'"),
    "failing import": ({"packages": ["pdo_demo_broken"]},
                       "env.packages: cannot import 'pdo_demo_broken': pdo_demo_broken needs the reach simulator"),
    "unknown id": ({"id": "Foo-v0"}, "env.id 'Foo-v0' is not registered (after importing env.packages "
                                     "['pdo_demo_task'])"),
    "id without its package": ({"packages": []}, "env.id 'PdoDemo/Reach-v0' is not registered (env.packages is empty)"),
    "unknown descriptor": ({"descriptor": "nope"}, "env.descriptor: unknown descriptor 'nope'; known: "),
    "descriptor module": ({"descriptor": "nomod.sub:f"}, "cannot import 'nomod.sub'"),
    "descriptor function": ({"descriptor": "pdo_demo_task.descriptors:missing"},
                            "module 'pdo_demo_task.descriptors' has no 'missing'"),
    "not a function": ({"descriptor": "pdo_demo_task.descriptors:NOT_A_FUNCTION"}, "'NOT_A_FUNCTION' is a int"),
    "malformed reference": ({"descriptor": "pdo_demo_task.descriptors:"}, "neither a registered name nor"),
}


@pytest.mark.parametrize("mode", ["serial", "processes"])
@pytest.mark.parametrize("case", sorted(REFUSALS))
def test_a_task_that_cannot_be_built_is_refused_before_anything_starts(case, mode, tmp_path, demo_importable,
                                                                       nothing_starts, monkeypatch):
    if case == "id without its package":  # the id is known only through the package: a fresh registry
        from gymnasium.envs.registration import registry

        monkeypatch.delitem(registry, "PdoDemo/Reach-v0", raising=False)
    env, message = REFUSALS[case]
    with pytest.raises(ValueError) as refused:
        pdo.run(task(tmp_path, **env), mode=mode, run_dir=tmp_path / "run")
    assert message in str(refused.value)
    assert not (tmp_path / "run").exists()
    if case != "malformed reference":
        assert isinstance(refused.value, TaskError)


def test_pdo_run_reports_the_refusal_as_a_config_error(tmp_path, demo_importable, nothing_starts, usage_error):
    import yaml

    from pdo.cli.app import main

    path = tmp_path / "task.yaml"
    path.write_text(yaml.safe_dump(task(tmp_path, packages=["nopkg"])))
    handlers = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT)}  # pdo run installs its own
    try:
        line = usage_error(main, ["run", str(path), "--run-dir", str(tmp_path / "run")])
        assert line.startswith("pdo run: env.packages: cannot import 'nopkg'"), line
    finally:
        for signum, handler in handlers.items():
            signal.signal(signum, handler)
    assert not (tmp_path / "run").exists()


def test_pdo_config_show_documents_env_packages(tmp_path, capsys):
    from pdo.cli.app import main

    assert main(["config", "show"]) == 0
    shown = capsys.readouterr().out
    assert "  packages: []" in shown and "rl-zoo's --gym-packages" in shown


def test_a_serial_run_imports_env_packages_and_uses_the_users_descriptor(tmp_path, demo_importable, monkeypatch):
    """Nothing but ``env.packages`` imports the task (serial mode: in pdo.run's own process), and
    every descriptor the archive holds came from the user's function, resolved by import."""
    from gymnasium.envs.registration import registry

    import pdo.agent.evaluation as evaluation

    forget_demo_task(monkeypatch)
    seen, resolve = [], evaluation.get_descriptor

    def resolve_and_record(name):
        describe = resolve(name)
        assert name == REFERENCE and describe.__module__ == "pdo_demo_task.descriptors"

        def recorded(episode):
            seen.append(tuple(describe(episode)))
            return np.asarray(seen[-1])

        return recorded

    monkeypatch.setattr(evaluation, "get_descriptor", resolve_and_record)
    summary = pdo.run(task(tmp_path), mode="serial", run_dir=tmp_path / "run")
    archive = pdo.load_run(tmp_path / "run").archive
    assert "PdoDemo/Reach-v0" in registry and "pdo_demo_task" in sys.modules
    assert summary.learner_env_steps == [96, 96] and summary.diversity_phases >= 1
    assert len(seen) >= 8  # 2 learners x 4 evaluations of 1 episode, plus the diversified agents
    assert len(archive) >= 1 and {tuple(e.descriptor) for e in archive} <= set(seen)


def test_the_lockstep_hub_imports_env_packages_before_it_builds_the_env(tmp_path, demo_importable, monkeypatch):
    from pdo.config import RunConfig
    from pdo.coordinator.lockstep_hub import hub_settings

    forget_demo_task(monkeypatch)
    settings = hub_settings(RunConfig(**task(tmp_path) | {"method": "dvd"}))
    assert (settings.obs_dim, settings.action_dim, settings.kernel) == (2, 1, "w2")


@pytest.mark.slow
def test_a_processes_run_imports_the_users_package_in_every_worker(tmp_path, demo_importable, free_port):
    """The env and the descriptor name exist only once ``pdo_demo_task`` is imported: the archive,
    learners and diversifier build the env in processes of their own, so each imported it."""
    config = task(tmp_path, descriptor="demo_final_position")
    config["zenoh"] = {"listen": [f"tcp/127.0.0.1:{free_port}"]}
    summary = pdo.run(config, mode="processes", run_dir=tmp_path / "run", max_restarts=0)
    record = pdo.load_run(tmp_path / "run")
    assert summary.learner_env_steps == [96, 96]
    assert summary.stats.num_submissions >= 8 and len(record.archive) >= 1
    assert not [e for e in read_rows(tmp_path / "run" / "events.csv") if "restart" in e["event"]]
    logs = {path.name: path.read_text() for path in (tmp_path / "run" / "logs").glob("*.log")}
    assert sorted(logs) == ["archive-0.log", "diversifier-0.log", "learner-0.log", "learner-1.log"]
    assert not [name for name, text in logs.items() if "Traceback" in text]  # no worker died (max_restarts=0)
    assert all(-0.5 <= e.descriptor[0] <= 0.5 for e in record.archive)
