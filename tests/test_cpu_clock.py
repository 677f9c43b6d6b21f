"""The learner's CPU accounting by part (pdo/records/cpu_clock.py), which bench/run_efficiency.py reads."""

from __future__ import annotations

import time

from pdo.config import RunConfig
from pdo.learner.ppo import PPOLearner
from pdo.records.cpu_clock import PARTS, CpuClock


def test_waiting_is_not_charged_and_work_is():
    clock = CpuClock()
    since = clock.now()
    time.sleep(0.2)
    since = clock.charge("env", since)
    deadline = time.perf_counter() + 0.2
    while time.perf_counter() < deadline:
        pass
    clock.charge("update", since)
    assert clock.seconds["env"] < 0.02  # a sleep costs no CPU
    assert 0.1 < clock.seconds["update"] <= 0.25
    columns = clock.columns()
    assert set(columns) == {f"cpu_{part}_s" for part in PARTS} | {"cpu_s"}
    assert float(columns["cpu_s"]) >= float(columns["cpu_update_s"])


def test_a_learners_parts_add_up_inside_its_iterations():
    config = RunConfig.model_validate({"env": {"id": "Pendulum-v1", "num_envs": 2, "eval_episodes": 1},
                                       "learner": {"ppo": {"num_steps": 64, "minibatch_size": 32,
                                                           "update_epochs": 2}}})
    learner = PPOLearner(config, seed=0)
    before = time.thread_time()
    for _ in range(3):
        learner.train_iteration()
    learner.evaluate(episodes=1)
    spent = time.thread_time() - before
    cpu = learner.cpu.seconds
    assert all(cpu[part] > 0 for part in PARTS), cpu
    assert cpu["env"] + cpu["policy"] <= cpu["rollout"]  # both happen inside the rollout
    assert cpu["rollout"] + cpu["update"] + cpu["eval"] <= spent
    assert cpu["rollout"] + cpu["update"] + cpu["eval"] > 0.8 * spent  # the iteration is all parts
