"""Each role's logic on the in-process bus: no subprocess, no port, no sleep.

The roles are the service's own classes; here every message still goes through encoding and the
wiring of pdo/wire/wiring.py, so what passes here is what the workers do.
"""

import threading

import numpy as np
import pytest
import torch

from pdo.agent.schema import AgentSchema
from pdo.archive_service.service import ArchiveService
from pdo.config import RunConfig
from pdo.coordinator.round_keeper import RoundKeeper
from pdo.diversifier import local as diversity_learner_module
from pdo.diversifier.worker import DiversifierWorker
from pdo.learner.worker import LearnerWorker
from pdo.records.runlog import read_rows
from pdo.wire import protocol
from pdo.wire.bus import LocalBus, RefusedError
from pdo.wire.keys import RunKeys
from pdo.wire.protocol import (
    AgentSubmission,
    ArchiveStatsReply,
    Command,
    EliteInfo,
    LearnerStatus,
    RoundStatus,
    StateSample,
    SubmitReply,
)
from pdo.wire.wiring import WATCHES, WIRING, connect, hold_liveliness, watch_liveliness

CONFIG = RunConfig(
    run_id="local", method="pdo", population=2,
    env={"id": "Pendulum-v1", "num_envs": 2, "eval_episodes": 1, "descriptor": "mean_action"},
    learner={"eval_interval": 1, "ppo": {"num_steps": 32, "minibatch_size": 32, "update_epochs": 1,
                                         "hidden_sizes": [8]}},
    archive={"kind": "priority", "capacity": 8},
    diversity={"epochs": 2, "states_per_batch": 16, "state_buffer_size": 64, "include_std": False},
    exploitation={"start_steps": 0}, budget={"env_steps_per_learner": 192},
    logging={"tensorboard": False, "progress": False},
)
KEYS = RunKeys("local")


@pytest.fixture
def system(tmp_path):
    bus = LocalBus()
    archive = ArchiveService(CONFIG, tmp_path, bus)
    yield bus, archive, tmp_path
    archive.close()
    bus.close()


def _submission(name: str, fitness: float) -> AgentSubmission:
    info = EliteInfo(id=name, fitness=fitness)
    state = protocol.tensor_dict(AgentSchema.for_run(CONFIG).example())  # the run's layout, all zeros
    return AgentSubmission(request_id=name, info=info, state=state)


def test_the_archive_role_serves_refuses_and_stops_on_command(system):
    bus, archive, _ = system
    assert bus.request(KEYS.archive_submit, _submission("a", 1.0), SubmitReply).inserted
    with pytest.raises(RefusedError, match="expected a agent_submission"):
        bus.request(KEYS.archive_submit, Command(action="stop"), SubmitReply)
    stats = bus.request(KEYS.archive_stats, None, ArchiveStatsReply)
    assert (stats.num_elites, stats.num_submissions, stats.max_fitness) == (1, 1, 1.0)
    assert archive.poll()
    bus.publisher(KEYS.archive_command).put(Command(action="stop"))
    assert not archive.poll()


def test_a_learner_submits_round_one_then_exploits_what_it_is_told(system):
    bus, archive, run_dir = system
    reports = connect(bus, "coordinator", KEYS, handlers={"status": lambda *_: None, "join": lambda *_: None})
    learners = [LearnerWorker(CONFIG, i, run_dir, bus, deterministic_ids=True) for i in range(2)]
    try:
        for learner in learners:
            learner.begin()
        assert sorted(e.id for e in archive.book.archive) == ["l0-0", "l1-0"]  # acknowledged at once
        assert not list((run_dir / "learners" / "0" / "pending").glob("*"))
        statuses = reports.statuses.snapshot()
        assert {s.learner: s.evaluations for s in statuses.values()} == {0: 1, 1: 1}

        # told to take learner 1's agent: learner 0 loads its policy, optimiser and normalisers
        reports.learner_commands[0].put(Command(action="exploit", elite_id="l1-0", round=3))
        learners[0].train_to_next_evaluation()
        (report,) = reports.exploits.drain()
        assert (report.learner, report.round, report.requested, report.loaded) == (0, 3, "l1-0", "l1-0")
        # an elite that is gone: another uniform sample instead, and the report says so
        reports.learner_commands[1].put(Command(action="exploit", elite_id="l9-9", round=4))
        learners[1].train_to_next_evaluation()
        (report,) = reports.exploits.drain()
        assert report.loaded is not None and report.loaded != "l9-9" and "gone" in report.detail
        # stop: no more training
        reports.learner_commands[0].put(Command(action="stop"))
        steps = learners[0].learner.env_steps
        assert not learners[0].iterate() and learners[0].done and learners[0].learner.env_steps == steps
    finally:
        for learner in learners:
            learner.close()
        reports.close()


def test_the_exploited_learner_holds_the_elites_weights(system):
    bus, archive, run_dir = system
    learners = [LearnerWorker(CONFIG, i, run_dir, bus, deterministic_ids=True) for i in range(2)]
    try:
        for learner in learners:
            learner.begin()
        learners[1].train_to_next_evaluation()  # l1-64: different weights from l0's
        elite = archive.book.archive.get("l1-64").agent["state"]
        learners[0]._exploit("l1-64")
        own = {k: v.detach().numpy() for k, v in learners[0].learner.policy.state_dict().items()}
        assert all(np.array_equal(own[name.removeprefix("policy.")], array)
                   for name, array in elite.items() if name.startswith("policy."))
    finally:
        for learner in learners:
            learner.close()


def test_the_diversifier_runs_the_phase_a_round_owes_and_only_then(system):
    bus, archive, run_dir = system
    learners = [LearnerWorker(CONFIG, i, run_dir, bus, deterministic_ids=True) for i in range(2)]
    diversifier = DiversifierWorker(CONFIG, run_dir, bus, threading.Event(), deterministic_ids=True)
    rounds = bus.publisher(KEYS.coordinator_round)
    try:
        for learner in learners:
            learner.begin()
            learner.train_to_next_evaluation()  # publishes 16 states
        assert not diversifier.step()  # no round owes a phase yet
        rounds.put(RoundStatus(round=2, env_steps=64, started=True, phases_due=1, last_phase_round=2))
        assert diversifier.step()
        assert not diversifier.step()  # answered: nothing owed until the next round calls for one
        (phase,) = read_rows(run_dir / "diversifier" / "phases.csv")
        assert (phase["phase"], phase["round"], phase["phases_due"], phase["agents"]) == ("0", "2", "1", "2")
        diversified = [e for e in archive.book.archive if e.origin == "diversity"]
        assert archive.book.num_submissions == 6  # 4 from the learners, 2 from the phase
        for elite in diversified:  # completed from its parent: a whole agent
            assert any(name.startswith("value.") for name in elite.agent["state"])
    finally:
        diversifier.close()
        for learner in learners:
            learner.close()


def test_the_round_keeper_counts_rounds_and_replaces_the_worst_learner(system, tmp_path):
    bus, _, _ = system
    for name, fitness in (("a", 5.0), ("b", 7.0)):
        bus.request(KEYS.archive_submit, _submission(name, fitness), SubmitReply)
    events = []
    ports = connect(bus, "coordinator", KEYS, handlers={"status": lambda *_: None, "join": lambda *_: None})
    keeper = RoundKeeper(CONFIG, ports, tmp_path, lambda *args: events.append(args))
    learner_ports = [connect(bus, "learner", KEYS, i) for i in range(2)]
    rounds = bus.latest(KEYS.coordinator_round, RoundStatus)
    try:
        def report(index, evaluations, fitness):
            learner_ports[index].status.put(LearnerStatus(learner=index, env_steps=64 * (evaluations - 1),
                                                          evaluations=evaluations, fitness=fitness))

        report(0, 1, -3.0)
        assert keeper.update() is None  # learner 1 has not evaluated yet
        report(1, 1, -1.0)
        found = keeper.update()
        assert (found.number, found.started, found.exploit, found.diversify) == (1, True, 0, True)
        (command,) = learner_ports[0].commands.drain()
        assert command.action == "exploit" and command.elite_id in ("a", "b") and command.round == 1
        assert learner_ports[1].commands.drain() == []
        assert rounds.snapshot()[KEYS.coordinator_round].phases_due == 1
        report(1, 2, 9.0)
        assert keeper.update() is None  # a round needs both
        report(0, 2, 10.0)
        assert keeper.update().exploit == 1  # now learner 1 is the worst
        (row1, row2) = read_rows(tmp_path / "rounds.csv")
        assert (row1["exploit_learner"], row2["exploit_learner"], row2["archive_size"]) == ("0", "1", "2")
    finally:
        keeper.close()
        ports.close()
        for p in learner_ports:
            p.close()


def test_every_published_key_has_a_listener_and_every_query_a_server_of_the_same_types():
    keys = RunKeys("w")
    listeners = [(role, p) for role, ports in WIRING.items() for p in ports if p.kind in ("inbox", "latest")]
    servers = [(role, p) for role, ports in WIRING.items() for p in ports if p.kind.startswith("serve")]
    from pdo.wire.bus import intersects

    for role, port in ((r, p) for r, ports in WIRING.items() for p in ports):
        key = port.key(keys, 3, **({"elite_id": "e1"} if port.kind == "ask" and port.name == "elite" else {}))
        if port.kind == "publish":
            matches = [(r, p) for r, p in listeners if intersects(p.key(keys, 3), key)]
            # the archive's stats publication is for outside clients (pdo status and dashboards)
            assert matches or (role, port.name) == ("archive", "stats_out"), (role, port.name)
            assert all(p.message is port.message for _, p in matches), (role, port.name)
        elif port.kind == "ask":
            (server,) = [(r, p) for r, p in servers if intersects(p.key(keys, 3), key)]
            assert (server[1].message, server[1].reply) == (port.message, port.reply), (role, port.name)


def test_liveliness_watches_follow_the_wiring_table_and_refuse_any_other():
    """pdo.wire.wiring.WATCHES: each role sees the tokens it is declared to watch, and no watch outside it."""
    bus, keys, seen = LocalBus(), RunKeys("w"), []
    tokens = [hold_liveliness(bus, role, keys, index) for role, index in
              (("coordinator", 0), ("archive", 0), ("learner", 2), ("diversifier", 0))]
    watch = watch_liveliness(bus, "learner", keys, lambda key, alive: seen.append((key, alive)))
    assert sorted(k for k, alive in seen if alive) == sorted([keys.alive("archive"), keys.alive("coordinator")])
    everyone = []
    watch_liveliness(bus, "coordinator", keys, lambda key, alive: everyone.append(key)).close()
    assert len(set(everyone)) == 4 and WATCHES["coordinator"] == ("*",)
    with pytest.raises(ValueError, match="does not watch archive"):
        watch_liveliness(bus, "diversifier", keys, lambda key, alive: None, of="archive")
    tokens[1].close()  # the archive goes
    assert (keys.alive("archive"), False) in seen
    watch.close()
    for token in tokens:
        token.close()


def test_a_role_must_answer_exactly_the_queries_it_is_wired_to_serve():
    bus = LocalBus()
    with pytest.raises(ValueError, match="serves"):
        connect(bus, "archive", KEYS, handlers={"stats": lambda *_: None})
    with pytest.raises(ValueError, match="unknown role"):
        connect(bus, "router", KEYS)
    ports = connect(bus, "learner", KEYS, 0)
    with pytest.raises(AttributeError, match="no port 'round'"):
        ports.round  # noqa: B018
    ports.states.put(StateSample(learner=0, env_steps=0, obs=protocol.WireTensor.from_array(np.zeros((1, 3),
                                                                                                  np.float32))))


def _foreign(name: str, fitness: float) -> AgentSubmission:
    """A well-formed agent of another run: one hidden layer of 64, not this run's 8."""
    other = CONFIG.model_copy(update={"learner": CONFIG.learner.model_copy(update={
        "ppo": CONFIG.learner.ppo.model_copy(update={"hidden_sizes": [64]})})})
    state = protocol.tensor_dict(AgentSchema.for_run(other).example())
    return AgentSubmission(request_id=name, info=EliteInfo(id=name, fitness=fitness), state=state)


def test_agents_of_another_layout_are_refused_and_skipped_where_they_got_in(system):
    """The reproduced defect: foreign agents outranked the real ones, and every diversifier restart
    then failed in load_state_dict; a state sample of another width crashed it too."""
    bus, archive, run_dir = system
    with pytest.raises(RefusedError, match=r"policy.*this run's agents hold float32"):
        bus.request(KEYS.archive_submit, _foreign("foreign", 100.0), SubmitReply)
    huge = _submission("huge", 100.0).model_copy(update={"state": {
        **_submission("huge", 100.0).state, "extra": protocol.WireTensor.from_array(np.zeros(1 << 18, np.float32))}})
    with pytest.raises(RefusedError, match="'extra' is not part of this run's agents"):
        bus.request(KEYS.archive_submit, huge, SubmitReply)
    assert len(archive.book.archive) == 0
    # foreign agents already inside (an older build let them in): the roles skip them
    archive.book.schema = None
    for name in ("f1", "f2"):
        assert bus.request(KEYS.archive_submit, _foreign(name, 100.0), SubmitReply).inserted
    learners = [LearnerWorker(CONFIG, i, run_dir, bus, deterministic_ids=True) for i in range(2)]
    diversifier = DiversifierWorker(CONFIG, run_dir, bus, threading.Event(), deterministic_ids=True)
    try:
        for learner in learners:
            learner.begin()
            learner.train_to_next_evaluation()
        bus.publisher(KEYS.learner_states(0)).put(protocol.StateSample(
            learner=0, env_steps=0, obs=protocol.WireTensor.from_array(np.zeros((4, 7), np.float32))))
        bus.publisher(KEYS.coordinator_round).put(RoundStatus(round=2, env_steps=64, started=True, phases_due=1,
                                                              last_phase_round=2))
        # the top 2 are foreign: skipped, and the phase runs on the next two (issue 29: it used to wait for ever)
        assert diversifier.step() and not {"f1", "f2"} & set(diversifier.last_status.agents)
        assert len(diversifier.core.states) == 32  # the 7-wide sample was skipped
        before = {k: v.clone() for k, v in learners[0].learner.policy.state_dict().items()}
        learners[0]._exploit("f1", 3)
        after = learners[0].learner.policy.state_dict()
        assert all(torch.equal(before[k], after[k]) for k in before)  # refused, nothing changed
    finally:
        diversifier.close()
        for learner in learners:
            learner.close()


@pytest.mark.parametrize("c", [1.0, 2.5])
def test_the_round_keepers_ucb_bandit_takes_the_configs_constant(tmp_path, c):
    config = RunConfig.model_validate(CONFIG.model_dump() | {"method": "dse_ucb", "diversity": {"enabled": False},
                                                             "bandit": {"algorithm": "ucb", "ucb_c": c}})
    bus = LocalBus()
    try:
        ports = connect(bus, "coordinator", KEYS, handlers={"status": lambda *_: None, "join": lambda *_: None})
        keeper = RoundKeeper(config, ports, tmp_path, lambda *args: None)
        assert keeper.lambdas.bandit.c == c
    finally:
        bus.close()


def _absurd(name: str, fault: str) -> AgentSubmission:
    """The right layout, absurd values: a normaliser that never counted, or weights of 3e38."""
    state = AgentSchema.for_run(CONFIG).example()
    if fault == "count":
        state["obs_norm.count"] = np.zeros((), np.float64)
    else:
        state["policy.trunk.0.weight"] = np.full_like(state["policy.trunk.0.weight"], 3e38)
    return AgentSubmission(request_id=name, info=EliteInfo(id=name, fitness=1e6), state=protocol.tensor_dict(state))


def test_agents_of_absurd_values_are_refused_and_skipped_where_they_got_in(system):
    """The reproduced defect (issue 29): two submissions at fitness 1e6 with obs_norm.count = 0 or
    policy weights of 3e38 made every diversity phase raise; the diversifier was restarted 3 times
    and gone, and the learners' exploitations of them failed."""
    bus, archive, run_dir = system
    with pytest.raises(RefusedError, match=r"obs_norm.count.*must be > 0"):
        bus.request(KEYS.archive_submit, _absurd("no-count", "count"), SubmitReply)
    with pytest.raises(RefusedError, match=r"policy.trunk.0.weight.*outside"):
        bus.request(KEYS.archive_submit, _absurd("huge", "weights"), SubmitReply)
    assert len(archive.book.archive) == 0
    # the same agents already inside (an older build let them in): the roles skip them and go on
    archive.book.schema = None
    for name, fault in (("no-count", "count"), ("huge", "weights")):
        assert bus.request(KEYS.archive_submit, _absurd(name, fault), SubmitReply).inserted
    learners = [LearnerWorker(CONFIG, i, run_dir, bus, deterministic_ids=True) for i in range(2)]
    diversifier = DiversifierWorker(CONFIG, run_dir, bus, threading.Event(), deterministic_ids=True)
    try:
        for learner in learners:
            learner.begin()
            learner.train_to_next_evaluation()
        bus.publisher(KEYS.coordinator_round).put(RoundStatus(round=2, env_steps=64, started=True, phases_due=1,
                                                              last_phase_round=2))
        assert diversifier.step()  # the absurd top 2 skipped: the phase ran on the next two
        (phase,) = read_rows(run_dir / "diversifier" / "phases.csv")
        assert phase["agents"] == "2" and not {"no-count", "huge"} & set(diversifier.last_status.agents)
        before = {k: v.clone() for k, v in learners[0].learner.policy.state_dict().items()}
        assert learners[0]._exploit("huge", 3) is None  # refused, reported, nothing changed
        assert all(torch.equal(before[k], v) for k, v in learners[0].learner.policy.state_dict().items())
        learners[0].train_to_next_evaluation()  # and it trains on
    finally:
        diversifier.close()
        for learner in learners:
            learner.close()


def test_a_phase_that_raises_skips_its_round_and_the_diversifier_goes_on(system, monkeypatch):
    bus, _, run_dir = system
    for name in ("a", "b"):
        bus.request(KEYS.archive_submit, _submission(name, 1.0), SubmitReply)
    diversifier = DiversifierWorker(CONFIG, run_dir, bus, threading.Event(), deterministic_ids=True)
    rounds = bus.publisher(KEYS.coordinator_round)
    try:
        bus.publisher(KEYS.learner_states(0)).put(StateSample(
            learner=0, env_steps=0, obs=protocol.WireTensor.from_array(np.zeros((32, 3), np.float32))))

        def raising(*_args, **_kwargs):
            raise ValueError("K contains NaN or infinite entries")

        monkeypatch.setattr(diversity_learner_module, "diversify", raising)
        rounds.put(RoundStatus(round=2, env_steps=64, started=True, phases_due=1, last_phase_round=2))
        assert not diversifier.step() and diversifier.failed_phases == 1  # logged, not raised
        assert not diversifier.step()  # its round is not retried in a loop
        monkeypatch.undo()
        rounds.put(RoundStatus(round=3, env_steps=128, started=True, phases_due=2, last_phase_round=3))
        assert diversifier.step()  # the next round's phase runs
    finally:
        diversifier.close()
