"""The one ``pdo`` command: its subcommands, the shared config arguments, ``pdo config show``, the aliases."""

import importlib
import re
import signal
import socket
import subprocess
import sys
import threading
import tomllib
from pathlib import Path

import pytest
import yaml

from pdo.cli import app as cli
from pdo.cli import args as cli_args
from pdo.config import RunConfig
from pdo.config.defaults import default_config
from pdo.config.loader import load_config
from pdo.coordinator import supervisor

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke" / "pdo-pendulum.yaml"
BIN = Path(sys.executable).parent
SUBCOMMANDS = ("run", "worker", "router", "status", "archive", "evaluate", "train", "demo", "dogfight-replay", "config",
               "experiment", "report")
SCRIPTS = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]


def _pdo(*args: str, script: str = "pdo") -> subprocess.CompletedProcess:
    """The installed console script, as a user runs it."""
    return subprocess.run([str(BIN / script), *args], capture_output=True, text=True, timeout=120, cwd=ROOT)


def _help(capsys, call, *argv: str) -> str:
    with pytest.raises(SystemExit) as stop:
        call(list(argv))
    assert stop.value.code == 0
    return capsys.readouterr().out


@pytest.fixture
def fake_run(monkeypatch):
    """``pdo.api.run`` recorded instead of run; the signal handlers ``pdo run`` installs are put back."""
    import pdo.api

    calls = []

    def record(config, **kwargs):
        calls.append((config, kwargs))
        signal.getsignal(signal.SIGTERM)(signal.SIGTERM, None)  # what a `kill` does to the run
        return None

    monkeypatch.setattr(pdo.api, "run", record)
    handlers = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT)}
    yield calls
    for signum, handler in handlers.items():
        signal.signal(signum, handler)


def test_pdo_help_lists_every_subcommand_without_loading_torch():
    result = _pdo("--help")
    assert result.returncode == 0, result.stderr
    listed = re.findall(r"^    (\S+)", result.stdout, flags=re.MULTILINE)
    assert listed == list(SUBCOMMANDS)
    for alias in ("pdo-coordinator", "pdo-worker", "pdo-train", "pdo-demo", "pdo-dogfight-replay", "pdo-experiment"):
        assert alias in result.stdout
    # the subcommands' modules load only when chosen: `pdo status` is a light client
    code = ("import sys\nfrom pdo.cli.app import main\n"
            "for argv in (['--help'], ['status', '--help'], ['config', 'show', '--help']):\n"
            "    try:\n        main(argv)\n    except SystemExit:\n        pass\n"
            "print(sorted(m for m in ('torch', 'gymnasium', 'pdo.cli.train') if m in sys.modules))")
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert loaded.returncode == 0, loaded.stderr
    assert loaded.stdout.strip().splitlines()[-1] == "[]"


def test_pdo_run_help_lists_the_config_sections(capsys):
    text = _help(capsys, cli.main, "run", "--help")
    assert text.startswith("usage: pdo run")
    sections = text.split("config sections")[1]
    for name in RunConfig.model_fields:
        assert re.search(rf"^  {name}\s", sections, flags=re.MULTILINE), name
    assert re.search(r"^  population\s+Number of reward learners M\.", sections, flags=re.MULTILINE)
    assert re.search(r"^  archive\s+MAP-Elites grid or fitness priority queue, and the QD-score offset\. kind grid:",
                     sections, flags=re.MULTILINE)
    flat = " ".join(sections.split())  # the help wraps lines wherever the words fall
    assert "capacity" in flat.split("kind priority:")[1].split(" diversity ")[0]
    for option in ("--set KEY=VALUE", "--run-dir", "--mode {processes,serial}", "--no-local-learners",
                   "--no-local-workers", "--max-restarts N", "[CONFIG]"):
        assert option in text, option


@pytest.mark.parametrize("argv", [[], *([name] for name in SUBCOMMANDS), ["archive", "export"], ["config", "show"]])
def test_help_texts_are_plain_text(capsys, argv):
    text = _help(capsys, cli.main, *argv, "--help")
    assert text.startswith(" ".join(["usage: pdo", *argv]))
    assert "``" not in text and ":mod:" not in text and ":func:" not in text
    if argv:  # a first-line description under the usage
        description = text.split("\n\n")[1]
        assert description and not description.startswith(("positional", "options")), text


def test_config_show_prints_yaml_with_descriptions_as_comments():
    result = _pdo("config", "show", str(SMOKE), "--set", "population=3")
    assert result.returncode == 0, result.stderr
    data = yaml.safe_load(result.stdout)
    assert data["population"] == 3
    assert data == load_config(SMOKE, ["population=3"]).model_dump(mode="json")
    lines = result.stdout.splitlines()
    assert "# Number of reward learners M." in lines
    assert lines[lines.index("# Number of reward learners M.") + 1] == "population: 3"
    assert "  # Gymnasium id, e.g. Hopper-v5 or pdo/Dogfight-v0." in lines  # nested sections too
    assert "    # Discount factor." in lines


def test_config_show_without_a_file_is_the_embedded_default(capsys):
    assert cli.main(["config", "show"]) == 0
    assert yaml.safe_load(capsys.readouterr().out) == default_config().model_dump(mode="json")


@pytest.mark.parametrize("path", [
    "configs/mujoco/hopper-pdo.yaml", "configs/dogfight/pdo.yaml", "configs/smoke/pdo-hopper-grid.toml"])
def test_commented_yaml_reads_back_as_the_config(path):
    config = load_config(ROOT / path)
    assert yaml.safe_load(cli_args.commented_yaml(config, header="h")) == config.model_dump(mode="json")


def test_a_malformed_set_is_refused_by_the_parser():
    result = _pdo("config", "show", "--set", "population")
    assert result.returncode == 2
    assert "argument --set: 'population' is not SECTION.FIELD=VALUE" in result.stderr
    assert "Traceback" not in result.stderr


@pytest.mark.parametrize(("override", "message"), [
    ("env.nope=1", "env.nope: Extra inputs are not permitted"),
    ("population=0", "population: Input should be greater than or equal to 1"),
])
@pytest.mark.parametrize("command", [["config", "show"], ["run"], ["run", str(SMOKE)]])
def test_an_invalid_set_is_one_clear_error(fake_run, command, override, message, capsys):
    with pytest.raises(SystemExit) as stop:
        cli.main([*command, "--set", override])
    assert stop.value.code == cli.USAGE_ERROR == 2
    text = capsys.readouterr().err
    assert len(text.strip().splitlines()) == 1, text
    assert text.startswith(f"pdo {' '.join(command[:2]) if command[0] == 'config' else 'run'}: ")
    assert message in text
    assert fake_run == []  # nothing started


def test_a_config_that_cannot_run_is_one_line():
    result = _pdo("run", "--mode", "serial", "--set", "method=dvd", "--set", "population=3", "--run-dir",
                  "/nonexistent/never")
    assert result.returncode == 2
    assert result.stderr.startswith("pdo run: method dvd trains its learners in a minibatch lockstep")
    assert "Traceback" not in result.stderr


def test_a_port_in_use_is_one_line(tmp_path, free_port):
    """Issue 29, item 7: pdo run on a port another process holds died with a raw zenoh.ZError traceback."""
    holder = socket.socket()
    holder.bind(("127.0.0.1", free_port))
    holder.listen()
    try:
        result = _pdo("run", str(SMOKE), "--set", f"zenoh.listen=[tcp/127.0.0.1:{free_port}]", "--run-dir",
                      str(tmp_path))
    finally:
        holder.close()
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    (line,) = result.stderr.strip().splitlines()
    assert line.startswith(f"pdo run: cannot listen on tcp/127.0.0.1:{free_port}: the address is in use"), line
    assert "zenoh.listen" in line and ".rs:" not in line


def test_pdo_coordinator_alone_runs_the_embedded_default_as_pdo_run(fake_run):
    assert cli.coordinator_alias([]) == 0
    assert cli.main(["run"]) == 0
    (config, kwargs), (same_config, same_kwargs) = fake_run
    assert config == same_config == default_config()
    assert kwargs.pop("stop").is_set() and same_kwargs.pop("stop").is_set()  # SIGTERM sets the stop event
    assert kwargs == same_kwargs == {"mode": "processes", "run_dir": None, "local_learners": True,
                                     "local_services": True, "max_restarts": 3, "resume": False,
                                     "shared_run_dir": False}


def test_pdo_run_passes_its_options_on(fake_run, tmp_path):
    assert cli.main(["run", str(SMOKE), "--set", "population=3", "--set=seed=7", "--run-dir", str(tmp_path),
                     "--mode", "serial", "--no-local-learners", "--max-restarts", "5"]) == 0
    assert cli.main(["run", str(SMOKE), "--no-local-workers", "--shared-run-dir"]) == 0
    (config, kwargs), (_, workers) = fake_run
    assert (config.population, config.seed, config.run_id) == (3, 7, "smoke-pendulum")
    assert isinstance(kwargs.pop("stop"), threading.Event)
    assert kwargs == {"mode": "serial", "run_dir": tmp_path, "local_learners": False, "local_services": True,
                      "max_restarts": 5, "resume": False, "shared_run_dir": False}
    assert (workers["local_learners"], workers["local_services"], workers["shared_run_dir"]) == (False, False, True)


def test_the_config_arguments_are_parsed_in_one_place(tmp_path):
    import argparse

    optional, required = argparse.ArgumentParser(), argparse.ArgumentParser()
    cli_args.add_config_arguments(optional)
    cli_args.add_config_arguments(required, optional=False)
    args = optional.parse_args(["--set", "population=4", "--set", "budget.env_steps_per_learner=64"])
    expected = default_config().model_dump(mode="json")
    expected["population"], expected["budget"]["env_steps_per_learner"] = 4, 64
    assert cli_args.config_from_args(args).model_dump(mode="json") == expected
    base = RunConfig(run_id="given", population=2)
    assert cli_args.config_from_args(optional.parse_args(["--set", "seed=3"]), default=base).seed == 3
    assert cli_args.config_from_args(optional.parse_args([str(SMOKE)]), default=base).run_id == "smoke-pendulum"
    with pytest.raises(SystemExit):
        required.parse_args(["--set", "population=4"])  # no config file


def test_demo_takes_the_config_positionally_and_by_its_old_option(monkeypatch):
    from pdo.cli import demo

    seen = []
    monkeypatch.setattr(demo, "run_demo", lambda config, console: seen.append(config) or
                        {"logdet_start": 0.0, "logdet_end": 1.0, "inserted": 0.0})
    assert cli.main(["demo", str(SMOKE), "--set", "population=3"]) == 0
    assert cli.demo_alias(["--config", str(SMOKE)]) == 0
    assert cli.main(["demo", "--env", "Pendulum-v1", "--population", "4", "--steps", "7"]) == 0
    assert [(c.run_id, c.population) for c in seen] == [("smoke-pendulum", 3), ("smoke-pendulum", 2), ("demo", 4)]
    assert (seen[2].env.id, seen[2].diversity.epochs) == ("Pendulum-v1", 7)


def test_the_worker_role_map_is_the_supervisor_s(capsys):
    from pdo.cli import worker as worker_command

    assert worker_command.MODULES is supervisor.MODULES
    text = _help(capsys, cli.worker, "--help")
    assert text.startswith("usage: pdo worker") and "{archive,diversifier,learner}" in text


def test_every_script_is_the_one_app_with_its_subcommand(monkeypatch, capsys):
    expected = {"pdo": None, "pdo-coordinator": "run", "pdo-worker": "worker", "pdo-train": "train",
                "pdo-demo": "demo", "pdo-dogfight-replay": "dogfight-replay", "pdo-experiment": "experiment"}
    assert set(SCRIPTS) == set(expected) and dict(cli.ALIASES) == {k: v for k, v in expected.items() if v}

    def load(target):
        module, name = target.split(":")
        return getattr(importlib.import_module(module), name)

    for script, sub in expected.items():  # the real app answers --help for each
        text = _help(capsys, load(SCRIPTS[script]), "--help")
        assert text.startswith(f"usage: pdo {sub} " if sub else "usage: pdo [-h]"), (script, text[:80])
    calls = []
    monkeypatch.setattr(cli, "main", lambda argv=None: calls.append(list(argv)) or 0)
    for script in expected:
        assert load(SCRIPTS[script])(["a", "--b"]) == 0
    assert calls == [[sub, "a", "--b"] if sub else ["a", "--b"] for sub in expected.values()]


@pytest.mark.parametrize(("script", "usage"), [("pdo-coordinator", "usage: pdo run"),
                                               ("pdo-worker", "usage: pdo worker"),
                                               ("pdo-dogfight-replay", "usage: pdo dogfight-replay")])
def test_the_installed_alias_scripts_run_the_app(script, usage):
    result = _pdo("--help", script=script)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(usage)


def test_pdo_worker_refused_exits_3_and_accepted_becomes_the_role_module(monkeypatch, tmp_path, capsys):
    from pdo.cli import worker as worker_command
    from pdo.wire.keys import RunKeys
    from pdo.wire.protocol import JoinReply

    replies = [JoinReply(accepted=False, reason="the run is over"),
               JoinReply(accepted=True, index=4, config_yaml=default_config().model_dump_json())]
    monkeypatch.setattr(worker_command, "_join", lambda args: (RunKeys("r1"), replies.pop(0)))
    argv = ["--connect", "tcp/10.0.0.1:7447", "--role", "learner", "--run-dir", str(tmp_path / "w")]
    with pytest.raises(SystemExit) as stop:
        cli.worker(argv)
    assert stop.value.code == worker_command.JOIN_REFUSED == 3
    assert "the run is over" in capsys.readouterr().err
    assert not (tmp_path / "w").exists()

    class Exec(Exception):
        pass

    def execv(path, command):
        raise Exec(path, command)

    monkeypatch.setattr(worker_command.os, "execv", execv)
    with pytest.raises(Exec) as became:
        cli.main(["worker", *argv, "--zenoh-config", str(tmp_path / "z.json5")])
    path, command = became.value.args
    assert path == sys.executable
    run_dir = tmp_path / "w"
    assert command == [sys.executable, "-m", supervisor.MODULES["learner"], "--config", str(run_dir / "config.yaml"),
                       "--run-dir", str(run_dir), "--index", "4", "--start-from-archive",
                       "--connect", "tcp/10.0.0.1:7447"]
    written = yaml.safe_load((tmp_path / "w" / "config.yaml").read_text())
    assert written["zenoh"]["config_file"] == str((tmp_path / "z.json5").resolve())


def test_the_old_module_paths_still_run_the_commands():
    """Older reports and scripts name python -m pdo.coordinator.experiment / pdo.coordinator.cli."""
    for module, argv, expected in (("pdo.coordinator.cli", ["--version"], "pdo "),
                                   ("pdo.coordinator.experiment", ["--help"], "usage: pdo experiment")):
        result = subprocess.run([sys.executable, "-m", module, *argv], capture_output=True, text=True, timeout=120)
        assert result.returncode == 0 and result.stdout.startswith(expected), (module, result.stderr)
