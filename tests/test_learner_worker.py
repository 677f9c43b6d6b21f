"""The learner worker's own rules, on a real Zenoh session (no archive needed)."""

import threading

import msgpack

from pdo.config import RunConfig
from pdo.learner.worker import LearnerWorker
from pdo.wire.transport import ZenohBus, open_router


def _config(port: int, steps: int) -> RunConfig:
    """One tiny PBT learner on Pendulum with a router of its own."""
    return RunConfig(
        method="pbt", population=1, diversity={"enabled": False},
        env={"id": "Pendulum-v1", "num_envs": 2, "eval_episodes": 1},
        learner={"eval_interval": 10, "ppo": {"num_steps": 32, "minibatch_size": 32, "hidden_sizes": [8]}},
        budget={"env_steps_per_learner": steps}, zenoh={"listen": [f"tcp/127.0.0.1:{port}"]},
    )


def test_a_resumed_learner_already_at_its_budget_submits_nothing_again(tmp_path, free_port):
    config = _config(free_port, 128)
    session = open_router(config.zenoh)
    pending = tmp_path / "learners" / "0" / "pending"
    try:
        first = LearnerWorker(config, 0, tmp_path, ZenohBus(session, owns_session=False))
        while first.learner.env_steps < 128:  # 2 iterations: the budget ends between evaluations
            first.learner.train_iteration()
        first._evaluate_and_queue()  # what run() does at the end: the last submission and checkpoint
        submitted = list(pending.glob("*.msg"))
        assert len(submitted) == 1
        submitted[0].unlink()  # the archive acknowledged it
        first.close()

        resumed = LearnerWorker(config, 0, tmp_path, ZenohBus(session, owns_session=False))
        assert resumed.restarted and resumed.learner.env_steps == 128 and resumed.learner.iteration == 2
        resumed.run(threading.Event())  # trains nothing: its weights were submitted already
        resumed.close()
        assert list(pending.glob("*.msg")) == []
        assert (tmp_path / "learners" / "0" / "submissions.csv").read_text().count("\n") == 1  # the header
    finally:
        session.close()


def test_an_unreadable_pending_submission_is_set_aside_and_the_rest_goes_on(tmp_path, free_port):
    config = _config(free_port, 64)
    session = open_router(config.zenoh)
    pending = tmp_path / "learners" / "0" / "pending"
    try:
        worker = LearnerWorker(config, 0, tmp_path, ZenohBus(session, owns_session=False))
        old = {"type": "agent_submission", "schema_version": 4, "request_id": "x"}  # a version-4 build's file
        (pending / "old.msg").write_bytes(msgpack.packb(old))
        worker._flush_pending(deadline=0.0)  # no archive: nothing else to wait for
        assert not (pending / "old.msg").exists()
        assert (tmp_path / "learners" / "0" / "refused" / "old.msg").read_bytes() == msgpack.packb(old)
        worker.close()
    finally:
        session.close()
