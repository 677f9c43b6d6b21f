"""The run's access control (pdo.wire.access): the generated ACL itself, then real Zenoh sessions on
127.0.0.1 where the router enforces it, then a whole run with the generated credentials."""

import io
import json
import stat
import subprocess
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
import zenoh
from rich.console import Console

import pdo
from pdo.cli import app as cli
from pdo.config import ZenohConfig
from pdo.config.loader import load_config
from pdo.records.run_dir import RunDir
from pdo.wire import access, protocol
from pdo.wire.keys import RunKeys
from pdo.wire.protocol import ArchiveStatsReply, Command, LearnerStatus
from pdo.wire.transport import TransportError, open_client, open_router, request_json
from pdo.wire.wiring import WIRING

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke" / "pdo-pendulum.yaml"
STATS = ArchiveStatsReply(kind="grid", num_elites=0, num_cells=40, coverage=0.0, qd_score=0.0)


def _allowed(acl: dict, subject: str, flow: str, message: str, key: str) -> bool:
    """Would the router allow it? (a rule matches when one of its key expressions includes the key)"""
    ids = {rule for policy in acl["policies"] if subject in policy["subjects"] for rule in policy["rules"]}
    return any(rule["id"] in ids and flow in rule["flows"] and message in rule["messages"]
               and any(zenoh.KeyExpr(k).includes(zenoh.KeyExpr(key)) for k in rule["key_exprs"])
               for rule in acl["rules"])


def test_the_acl_gives_each_role_its_own_keys_only():
    config = load_config(SMOKE, ["max_population=4"])
    keys, acl = RunKeys(config.run_id), access.access_control(config)
    assert acl["enabled"] and acl["default_permission"] == "deny"
    subjects = [s["id"] for s in acl["subjects"]]
    assert "user learner-3" in subjects and "user learner-4" not in subjects and "cert pdo-viewer" in subjects
    for port in WIRING["learner"]:  # every learner port is granted, for its own index only
        if port.kind == "publish":
            assert _allowed(acl, "user learner-0", "ingress", "put", port.key(keys, 0))
            assert not _allowed(acl, "user learner-0", "ingress", "put", port.key(keys, 1))
        elif port.kind == "inbox":
            assert _allowed(acl, "user learner-0", "ingress", "declare_subscriber", port.key(keys, 0))
            assert not _allowed(acl, "user learner-0", "ingress", "declare_subscriber", port.key(keys, 1))
    assert _allowed(acl, "user learner-0", "ingress", "query", keys.archive_elite_from("e1", "learner", 0))
    for subject in subjects:  # only the coordinator commands workers
        commands = (keys.learner_command(2), keys.archive_command, keys.diversifier_command)
        assert any(_allowed(acl, subject, "ingress", "put", k) for k in commands) == subject.endswith("coordinator")
    viewer = {(flow, message) for rule in acl["rules"] if rule["id"].startswith("user viewer:")
              for flow in rule["flows"] for message in rule["messages"]}
    assert viewer == {("ingress", "query"), ("egress", "reply")}
    for key in (keys.archive_stats, keys.archive_elites, keys.archive_elite("e1"), keys.coordinator_status):
        assert _allowed(acl, "user viewer", "ingress", "query", key)
    for sender in (keys.archive_submit, keys.archive_submit_from("learner", 0)):
        assert not _allowed(acl, "user viewer", "ingress", "query", sender)
    # each learner submits on its own key only (the key is its identity, pdo/wire/identity.py)
    assert _allowed(acl, "user learner-0", "ingress", "query", keys.archive_submit_from("learner", 0))
    for other in (keys.archive_submit_from("learner", 1), keys.archive_submit_from("diversifier"),
                  keys.archive_submit):
        assert not _allowed(acl, "user learner-0", "ingress", "query", other)
    assert _allowed(acl, "user diversifier", "ingress", "query", keys.archive_submit_from("diversifier"))
    assert _allowed(acl, "user archive", "ingress", "liveliness_token", keys.alive("archive"))
    assert not _allowed(acl, "user archive", "ingress", "liveliness_token", keys.alive("coordinator"))
    assert not _allowed(acl, "user learner-1", "ingress", "liveliness_token", keys.alive("learner", 0))


def test_the_credentials_are_private_fresh_and_gone_when_access_control_is_off(tmp_path):
    config = load_config(SMOKE, ["max_population=3"])
    first = access.prepare(config, tmp_path)
    creds = json.loads(RunDir(tmp_path).credentials.read_text())
    assert set(creds["users"]) == {"learner-0", "learner-1", "learner-2", "diversifier", "archive", "coordinator",
                                   "viewer"}
    assert first.dictionary_file.read_text().splitlines() == [f"{u}:{p}" for u, p in creds["users"].items()]
    assert stat.S_IMODE(RunDir(tmp_path).access.stat().st_mode) == 0o700
    paths = RunDir(tmp_path)
    for path in (paths.credentials, paths.dictionary, paths.acl):
        assert stat.S_IMODE(path.stat().st_mode) == 0o600
    access.prepare(config, tmp_path)
    assert access.login(tmp_path, "viewer") != ("viewer", creds["users"]["viewer"])  # a new password each start
    assert access.prepare(config.model_copy(update={"zenoh": config.zenoh.model_copy(
        update={"access_control": False})}), tmp_path) is None
    assert not RunDir(tmp_path).access.exists() and access.login(tmp_path, "viewer") is None


@pytest.fixture
def run(tmp_path, free_port):
    config = load_config(SMOKE, [f"zenoh.listen=[tcp/127.0.0.1:{free_port}]", "run_id=acl"])
    router = open_router(config.zenoh, access.prepare(config, tmp_path))  # the coordinator's session
    sessions = [router]

    def client(role: str, index: int = 0) -> zenoh.Session:
        sessions.append(open_client(config.zenoh, login=access.login(tmp_path, role, index)))
        return sessions[-1]

    yield SimpleNamespace(config=config, keys=RunKeys(config.run_id), router=router, client=client)
    for session in reversed(sessions):
        session.close()


def _until(predicate, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.1)
    return True


def test_a_client_without_the_runs_credentials_is_refused(run):
    with pytest.raises(zenoh.ZError, match="connect"):
        open_client(run.config.zenoh)
    with pytest.raises(zenoh.ZError, match="connect"):
        open_client(run.config.zenoh, login=("viewer", "not-the-password"))
    run.client("viewer")  # the run's own viewer gets in


def test_a_viewer_may_read_the_archive_but_not_submit_to_it_or_stop_it(run):
    keys, archive = run.keys, run.client("archive")
    served = []

    def answer(query: zenoh.Query) -> None:
        served.append(str(query.key_expr))
        query.reply(query.key_expr, protocol.to_json(STATS).encode())

    queryables = [archive.declare_queryable(key, answer) for key in (keys.archive_stats, keys.archive_submit_any)]
    commands = archive.declare_subscriber(keys.archive_command, zenoh.handlers.FifoChannel(16))
    viewer, learner = run.client("viewer"), run.client("learner", 0)
    assert _until(lambda: _answers(viewer, keys.archive_stats))  # a viewer reads
    assert _answers(learner, keys.archive_submit_from("learner", 0))  # a learner submits
    served.clear()
    assert not _answers(viewer, keys.archive_submit_from("learner", 0)) and served == []  # never reached the archive
    viewer.put(keys.archive_command, protocol.encode(Command(action="stop")))
    time.sleep(0.5)
    assert commands.try_recv() is None
    # the coordinator's stop goes through: the viewer's was refused, not merely late
    assert _until(lambda: run.router.put(keys.archive_command, protocol.encode(Command(action="stop")))
                  or commands.try_recv() is not None)
    for queryable in queryables:
        queryable.undeclare()


def _answers(session: zenoh.Session, key: str) -> bool:
    try:
        request_json(session, key, timeout=2.0)
        return True
    except TransportError:
        return False


def test_a_learner_cannot_publish_another_learners_status_or_read_its_commands(run):
    keys = run.keys
    seen: list[tuple[str, int]] = []
    statuses = run.router.declare_subscriber(keys.learner_status_all, lambda sample: seen.append(
        (str(sample.key_expr), protocol.decode(sample.payload.to_bytes(), LearnerStatus).learner)))
    learner0, learner1 = run.client("learner", 0), run.client("learner", 1)
    forged = learner0.declare_publisher(keys.learner_status(1))
    own = learner0.declare_publisher(keys.learner_status(0))
    spy = learner0.declare_subscriber(keys.learner_command(1), zenoh.handlers.FifoChannel(16))
    inbox = learner1.declare_subscriber(keys.learner_command(1), zenoh.handlers.FifoChannel(16))
    budget = run.config.budget.env_steps_per_learner
    forged.put(protocol.encode(LearnerStatus(learner=1, env_steps=budget, finished=True)))
    assert _until(lambda: own.put(protocol.encode(LearnerStatus(learner=0, env_steps=1))) or seen)
    forged.put(protocol.encode(LearnerStatus(learner=1, env_steps=budget, finished=True)))
    assert _until(lambda: run.router.put(keys.learner_command(1), protocol.encode(Command(action="stop")))
                  or inbox.try_recv() is not None)
    time.sleep(0.5)
    assert {key for key, _ in seen} == {keys.learner_status(0)} and {i for _, i in seen} == {0}
    assert spy.try_recv() is None
    statuses.undeclare()


def test_over_tls_each_roles_certificate_is_its_identity(tmp_path, free_port, monkeypatch):
    """Multi-host runs: no per-run passwords; the ACL matches the common names of deploy/make-certs.sh."""
    subprocess.run(["bash", str(ROOT / "deploy" / "make-certs.sh"), str(tmp_path / "certs"), "127.0.0.1"], check=True,
                   capture_output=True)
    monkeypatch.chdir(tmp_path)  # the JSON5 files name certs/ relative to the working directory
    files, endpoint = ROOT / "deploy" / "zenoh", [f"tls/127.0.0.1:{free_port}"]
    config = load_config(SMOKE, [f"zenoh.listen=[{endpoint[0]}]", f"zenoh.config_file={files / 'router.json5'}"])
    (tmp_path / "run").mkdir()
    router_access = access.prepare(config, tmp_path / "run")
    assert router_access.dictionary_file is None and not (RunDir(tmp_path / "run").credentials).exists()
    keys, sessions = RunKeys(config.run_id), [open_router(config.zenoh, router_access)]

    def client(role: str) -> zenoh.Session:
        sessions.append(open_client(ZenohConfig(connect=endpoint, config_file=files / f"{role}.json5")))
        return sessions[-1]

    try:
        archive, viewer, learner = client("archive"), client("viewer"), client("learner")
        queryables = [archive.declare_queryable(k, lambda q: q.reply(q.key_expr, protocol.to_json(STATS).encode()))
                      for k in (keys.archive_stats, keys.archive_submit_any)]
        assert _until(lambda: _answers(learner, keys.archive_submit_from("learner", 3)))  # a certificate: any index
        assert _answers(viewer, keys.archive_stats) and not _answers(viewer, keys.archive_submit_from("learner", 0))
        assert not _answers(learner, keys.archive_elites)  # the archive serves no elites here: nobody answers
        for queryable in queryables:
            queryable.undeclare()
    finally:
        for session in reversed(sessions):
            session.close()


@pytest.mark.slow
def test_a_run_with_its_generated_credentials_fills_its_archive_and_pdo_status_reads_it(tmp_path, free_port, capsys):
    endpoint = f"tcp/127.0.0.1:{free_port}"
    result = {}

    def status(*extra: str) -> int:
        try:
            return cli.main(["status", "--connect", endpoint, "--json", *extra])
        except SystemExit:  # pdo status: a transport error, as one line
            return 1

    thread = threading.Thread(target=lambda: result.update(summary=pdo.run(
        SMOKE, mode="processes", run_dir=tmp_path, console=Console(file=io.StringIO()),
        overrides=["budget.env_steps_per_learner=256", f"zenoh.listen=[{endpoint}]"])))
    thread.start()
    try:
        assert _until(lambda: RunDir(tmp_path).credentials.exists(), 30.0)
        assert _until(lambda: status("--run-dir", str(tmp_path)) == 0, 30.0)  # the run's viewer reads its status
        assert json.loads(capsys.readouterr().out)["run_id"] == "smoke-pendulum"
        assert status() == 1  # without the credentials: refused
    finally:
        thread.join(240)
    assert not thread.is_alive()
    assert result["summary"].stats is not None and result["summary"].stats.num_elites > 0
