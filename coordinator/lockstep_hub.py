"""The DvD lockstep hub's process shell: :class:`pdo.algorithms.lockstep.LockstepHub` on the bus, in a thread.

The coordinator runs it for the bandit methods (DvD, DSE-UCB, EDO-CS) and sets its ``weight``
(lambda) from the round keeper's bandit. Every closed step is a row of ``lockstep.csv``. A message
that breaks a rule is counted and dropped; an exception in one step is logged and the loop goes on.
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

from pdo.algorithms.lockstep import HubSettings, LockstepHub
from pdo.config import RunConfig
from pdo.config.user_packages import load_user_packages
from pdo.records.run_dir import RunDir
from pdo.records.runlog import RunLog
from pdo.wire.bus import Bus
from pdo.wire.keys import RunKeys
from pdo.wire.protocol import DIAGNOSTICS, LockstepInfo
from pdo.wire.wiring import connect

log = logging.getLogger(__name__)
LOCKSTEP = ("step", "time", "members", "answered", "weight", "det", "gather_obs_s", "gather_outputs_s", "logdet",
            "action_distance", "output_grad_norm", "reward_grad_norm", "diversity_grad_norm")


def _cell(value: float | None) -> str:
    return "" if value is None else f"{value:.6g}"


def hub_settings(config: RunConfig) -> HubSettings:
    """The hub's shapes from the run's spaces (built once, from the env the learners build)."""
    load_user_packages(config.env)  # pdo.run has imported them already; a no-op then, but not assumed
    env = gym.make(config.env.id, **config.env.kwargs)
    try:
        obs_dim = int(np.prod(env.observation_space.shape))
        discrete = isinstance(env.action_space, gym.spaces.Discrete)
        action_dim = int(env.action_space.n) if discrete else int(np.prod(env.action_space.shape))
    finally:
        env.close()
    div, lock = config.diversity, config.lockstep
    return HubSettings(obs_dim=obs_dim, action_dim=action_dim, kernel="jsd" if discrete else "w2", beta=div.beta,
                       include_std=div.include_std, normalization=div.normalization, population=config.population,
                       sample_size=lock.sample_size, gather_timeout_s=lock.gather_timeout_s, stale_s=lock.stale_s)


class HubThread:
    def __init__(self, config: RunConfig, bus: Bus, run_dir: Path) -> None:
        self.hub = LockstepHub(hub_settings(config), np.random.default_rng(config.seed_for("lockstep")),
                               started=time.monotonic())
        self.ports = connect(bus, "lockstep_hub", RunKeys(config.run_id))
        self.log = RunLog(RunDir(run_dir).lockstep, LOCKSTEP)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="lockstep-hub", daemon=True)
        self.errors = 0
        self._since: dict[str, list[float]] = {name: [] for name in DIAGNOSTICS}

    def start(self) -> HubThread:
        self._thread.start()
        return self

    def info(self) -> LockstepInfo:
        """For ``pdo status``: the steps so far and how long they waited."""
        records = list(self.hub.records)
        last = records[-1] if records else None
        waits = [r.gather_obs_s + r.gather_outputs_s for r in records[-100:]]
        return LockstepInfo(steps=self.hub.step, rejected=self.hub.rejected,
                            mean_step_wait_s=float(np.mean(waits)) if waits else None,
                            last_members=last.members if last else [], last_answered=last.answered if last else [])

    def misattributed(self) -> int:
        """Lockstep messages dropped because their body named another learner than their key."""
        return self.ports.obs.misattributed + self.ports.outputs.misattributed

    def take_diagnostics(self) -> dict[str, float]:
        """Means over the steps closed since the last call (a name none of them had is left out)."""
        taken, self._since = self._since, {name: [] for name in DIAGNOSTICS}
        return {name: float(np.mean(values)) for name, values in taken.items() if values}

    def _loop(self) -> None:
        pause = 2e-5
        while not self._stop.is_set():
            try:
                busy = self._once(time.monotonic())
            except Exception:  # one bad step must not end the hub
                self.errors += 1
                log.exception("lockstep hub: a step failed")
                busy = False
            pause = 2e-5 if busy else min(pause * 2, 1e-3)
            time.sleep(pause)

    def _once(self, now: float) -> bool:
        busy = False
        for message in self.ports.obs.drain():
            busy |= self.hub.offer_obs(message, now)
        for message in self.ports.outputs.drain():
            busy = True
            for index, reply in self.hub.offer_outputs(message, now):
                self.ports.grads[index].put(reply)
        closed = len(self.hub.records)
        states, replies = self.hub.poll(time.monotonic())
        if states is not None:
            self.ports.states.put(states)
        for index, reply in replies:
            self.ports.grads[index].put(reply)
        for record in self.hub.records[closed:]:
            self.log.write({"step": record.step, "time": f"{time.time():.3f}",
                            "members": " ".join(map(str, record.members)),
                            "answered": " ".join(map(str, record.answered)), "weight": record.weight,
                            "det": _cell(record.det), "gather_obs_s": f"{record.gather_obs_s:.4f}",
                            "gather_outputs_s": f"{record.gather_outputs_s:.4f}", "logdet": _cell(record.logdet),
                            "action_distance": _cell(record.action_distance),
                            "output_grad_norm": _cell(record.output_grad_norm),
                            "reward_grad_norm": _cell(record.reward_grad_norm),
                            "diversity_grad_norm": _cell(record.diversity_grad_norm)})
            for name in DIAGNOSTICS:
                if getattr(record, name) is not None:
                    self._since[name].append(getattr(record, name))
        del self.hub.records[:-100]  # the status reads the last hundred; the CSV has them all
        return busy or states is not None or bool(replies)

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self.ports.close()
        self.log.close()
