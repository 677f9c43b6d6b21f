"""One reward learner without transport: its policy iterations, evaluations, exploitation and records.

The serial runner's ``algorithm_1`` drives it directly; the learner process (``learner/worker.py``)
wraps the same object in its ports, its ``pending/`` queue and its commands. So both modes train,
sample states, evaluate, name agents and log exactly alike.
"""

from __future__ import annotations

import logging
import time
import uuid
from pathlib import Path

import numpy as np

from pdo.agent.layout import LOG_STD
from pdo.agent.schema import AgentSchema
from pdo.config import RunConfig
from pdo.records.cpu_clock import PARTS
from pdo.records.run_dir import RunDir
from pdo.records.runlog import RunLog
from pdo.wire import protocol
from pdo.wire.protocol import AgentSubmission, EliteInfo, EliteState, SubmitReply

from .factory import make_learner
from .state import checkpoint_file, learner_state, load_checkpoint, load_learner_state, save_checkpoint

log = logging.getLogger(__name__)
#: ``log_std``, here and in PROGRESS: the policy's mean log std (here the submitted agent's, there the
#: policy's after the iteration); empty for a discrete policy
SUBMISSIONS = ("id", "env_steps", "fitness", "inserted", "cell", "log_std")
#: the wait: DvD methods only (learner/joint_term.py); cpu_*: thread CPU seconds by part, and the process's, since
#: this process started (pdo/records/cpu_clock.py; a resumed or restarted learner counts from 0 again)
PROGRESS = ("time", "env_steps", "lockstep_wait_s", "log_std", *(f"cpu_{part}_s" for part in PARTS), "cpu_s")
#: ``origin``: the phase that made the elite (reward or diversity), so a run shows whether its learners went on from
#: diversified agents; ``fitness``: the elite's
EXPLOITS = ("time", "env_steps", "elite", "origin", "fitness")


class LocalLearner:
    """Learner ``index`` of a run: a PPO/PPG/DDES learner, the schema of its agents and its logs.

    ``deterministic_ids`` names each evaluated agent by learner and env steps (unique in a run
    directory, the same on every repetition) instead of a random id."""

    def __init__(self, config: RunConfig, index: int, run_dir: Path, deterministic_ids: bool = False) -> None:
        self.config, self.index, self.deterministic_ids = config, index, deterministic_ids
        self.paths = RunDir(run_dir).learner(index)
        self.paths.root.mkdir(parents=True, exist_ok=True)
        self.submissions = RunLog(self.paths.submissions, SUBMISSIONS)  # what became of each evaluated agent
        # training times, for overlap checks; TensorBoard scalars keyed by env steps (as pdo train's)
        self.progress = RunLog(self.paths.progress, PROGRESS, self.paths.tb if config.logging.tensorboard else None)
        self.exploits = RunLog(self.paths.exploits, EXPLOITS)
        self.learner = make_learner(config, config.seed_for("learner", index))
        self.schema = AgentSchema.build(config, self.learner.envs.single_observation_space,
                                        self.learner.envs.single_action_space)
        self.fitness: float | None = None  # the latest evaluation's, or the loaded elite's
        checkpoint = checkpoint_file(self.paths.checkpoint)  # an older run's last.pdoc too
        self.restarted = checkpoint is not None
        if checkpoint is not None:
            load_learner_state(self.learner, load_checkpoint(checkpoint))
            log.info("learner %d resumed at %d env steps", index, self.learner.env_steps)
        self.evaluated_at = self.learner.iteration  # a checkpoint is written at each evaluation
        self.rng = np.random.default_rng(config.seed_for("learner-states", index))

    @property
    def at_budget(self) -> bool:
        return self.learner.env_steps >= self.config.budget.env_steps_per_learner

    @property
    def evaluations(self) -> int:
        """Evaluations so far: the one before training, then one every ``eval_interval`` iterations."""
        return self.learner.iteration // self.config.learner.eval_interval + 1

    def iterate(self) -> tuple[np.ndarray, bool]:
        """One policy iteration: rollouts under the policy, then PPO's update on them. Returns a sample
        of the rollout's raw states (the diversity learner's buffer) and whether an evaluation is due."""
        started, steps = time.perf_counter(), self.learner.env_steps
        rollout, stats = self.learner.train_iteration()
        rate = (self.learner.env_steps - steps) / max(time.perf_counter() - started, 1e-9)
        scalars = {f"learner/{k}": float(v) for k, v in stats.items()} | {"learner/fps": rate}
        if rollout.episode_returns:
            scalars["learner/episode_return"] = float(np.mean(rollout.episode_returns))
        self.progress.scalars(scalars, self.learner.env_steps)
        flat = rollout.raw_obs.reshape(-1, rollout.raw_obs.shape[-1])
        count = min(len(flat), self.config.diversity.states_per_batch)
        states = flat[self.rng.choice(len(flat), size=count, replace=False)].astype(np.float32)
        return states, self.learner.iteration % self.config.learner.eval_interval == 0

    def log_progress(self) -> None:
        """progress.csv's row of the iteration just done (after its submission, in the process)."""
        term, log_std = self.learner.joint_term, self.learner.mean_log_std()
        self.progress.write({"time": f"{time.time():.3f}", "env_steps": self.learner.env_steps,
                             "lockstep_wait_s": "" if term is None else f"{term.counters.wait_s:.4f}",
                             "log_std": None if log_std is None else f"{log_std:.6f}"} | self.learner.cpu.columns())

    def train_round(self) -> list[np.ndarray]:
        """The reward phase of one round: policy iterations up to the next evaluation (or the budget).
        Returns each iteration's state sample."""
        samples = []
        while not self.at_budget:
            states, evaluated = self.iterate()
            self.log_progress()
            samples.append(states)
            if evaluated:
                break
        return samples

    def evaluate(self) -> tuple[AgentSubmission, dict[str, np.ndarray]]:
        """The paper's evaluation of the current policy, as the submission that offers it to the archive,
        and the learner state it carries (the checkpoint's)."""
        self.evaluated_at = self.learner.iteration
        evaluation = self.learner.evaluate()
        self.fitness = evaluation.fitness
        self.progress.scalars({"learner/eval_return": evaluation.fitness,
                               "learner/eval_return_std": float(np.std(evaluation.returns))}, self.learner.env_steps)
        descriptor = None if evaluation.descriptor is None else [float(d) for d in evaluation.descriptor]
        agent_id = (f"l{self.index}-{self.learner.env_steps}" if self.deterministic_ids
                    else f"l{self.index}-{uuid.uuid4().hex[:12]}")
        info = EliteInfo(id=agent_id, fitness=evaluation.fitness, descriptor=descriptor, origin="reward",
                         learner=self.index, step=self.learner.env_steps, time=time.time())
        state = learner_state(self.learner)
        return AgentSubmission(request_id=info.id, info=info, state=protocol.tensor_dict(state)), state

    def save_checkpoint(self, state: dict[str, np.ndarray], submission: AgentSubmission) -> None:
        """The evaluated state on disk, where a restart resumes (OSError: the disk's, for the caller)."""
        save_checkpoint(state, self.paths.checkpoint, self.config, submission.info.model_dump(mode="json"))

    def record(self, submission: AgentSubmission, reply: SubmitReply) -> None:
        """submissions.csv: what the archive made of an evaluated agent."""
        info = submission.info
        log_std = submission.state.get(LOG_STD)  # absent for a discrete policy
        self.submissions.write({"id": info.id, "env_steps": info.step, "fitness": f"{info.fitness:.6f}",
                                "inserted": int(reply.inserted), "cell": reply.cell,
                                "log_std": None if log_std is None else f"{float(log_std.to_numpy().mean()):.6f}"})

    def exploit(self, elite: EliteState) -> None:
        """PBT exploitation: take an archive agent's weights, optimiser and normalisers. A state that is
        not this run's layout (another run's agent, a forged one) raises ValueError and changes nothing."""
        state = protocol.numpy_dict(elite.state)
        self.schema.check_state(state)
        load_learner_state(self.learner, state, exploit=True)
        self.fitness = elite.info.fitness
        self.exploits.write({"time": f"{time.time():.3f}", "env_steps": self.learner.env_steps, "elite": elite.info.id,
                             "origin": elite.info.origin, "fitness": f"{elite.info.fitness:.6f}"})
        log.info("learner %d exploited elite %s", self.index, elite.info.id)

    def close(self) -> None:
        self.learner.close()
        for runlog in (self.submissions, self.progress, self.exploits):
            runlog.close()
