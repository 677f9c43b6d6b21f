"""The diversity learner without transport: its state buffer, one auxiliary phase, its records.

The serial runner's ``algorithm_1`` drives it directly; the diversifier process
(``diversifier/worker.py``) wraps the same object in its ports, its round ledger and its retries.
"""

from __future__ import annotations

import collections
import logging
import math
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

import pdo.envs  # noqa: F401  (registers the dogfight)
from pdo.agent.evaluation import evaluate_policy
from pdo.agent.schema import AgentSchema
from pdo.config import RunConfig
from pdo.records.run_dir import RunDir
from pdo.records.runlog import RunLog, read_rows
from pdo.wire import protocol
from pdo.wire.protocol import AgentSubmission, DiversifierStatus, EliteInfo, EliteState

from .phase import PhaseResult, diversify

log = logging.getLogger(__name__)
PHASES_CSV = ("phase", "round", "rounds_skipped", "phases_due", "started_at", "ended_at", "agents", "logdet_before",
              "logdet_after", "inserted", "det_after", "grad_norm", "distance_before", "distance_after")


@dataclass(frozen=True)
class DiversifiedAgents:
    """One phase's outcome: the phase's numbers, and its agents evaluated and ready for the archive
    (each names its parent, which the archive completes it from)."""

    round: int
    elites: list[EliteState]
    result: PhaseResult
    submissions: list[AgentSubmission]
    started: float


class DiversityLearner:
    """The paper's one diversity learner. ``deterministic_ids`` names diversified agents by phase
    and slot instead of a random id."""

    def __init__(self, config: RunConfig, run_dir: Path, deterministic_ids: bool = False) -> None:
        self.config, self.deterministic_ids = config, deterministic_ids
        self.paths = RunDir(run_dir).diversifier
        self.paths.root.mkdir(parents=True, exist_ok=True)
        self.states = collections.deque(maxlen=config.diversity.state_buffer_size)
        self.rng = np.random.default_rng(config.seed_for("diversifier"))
        probe = gym.make(config.env.id, **config.env.kwargs)
        self.spaces = (probe.observation_space, probe.action_space)
        probe.close()
        self.schema = AgentSchema.build(config, *self.spaces)
        self.phase = 0  # the next phase's number
        self.answered_due = 0  # the coordinator's count of due phases that the last phase answered
        rows = read_rows(self.paths.phases)
        if rows:  # a restart goes on from where it was, owing no phase for rounds already answered
            self.phase, self.answered_due = int(rows[-1]["phase"]) + 1, int(rows[-1]["phases_due"])
        # TensorBoard: each phase's log-determinants, keyed by the round it answers
        self.phases = RunLog(self.paths.phases, PHASES_CSV, self.paths.tb if config.logging.tensorboard else None)
        self.last_status: DiversifierStatus | None = None

    @property
    def width(self) -> int:
        return int(np.prod(self.spaces[0].shape))

    def add_states(self, obs: np.ndarray) -> None:
        """A learner's rollout states, into the buffer B the phase draws from (the oldest go first)."""
        self.states.extend(obs)

    @property
    def ready(self) -> bool:
        return len(self.states) >= self.config.diversity.states_per_batch

    def fits(self, elite: EliteState) -> bool:
        """An elite whose policy part is not this run's layout (another run's, a forged one), or whose
        values make no sense (a normaliser that never counted, weights of 3e38), is skipped."""
        try:
            self.schema.check_state(elite.state, part="policy")
            return True
        except ValueError as exc:
            log.warning("diversifier: skipped elite %s: %s", elite.info.id, exc)
            return False

    def diversify(self, elites: list[EliteState], round_: int) -> DiversifiedAgents:
        """Maximise J_D over the M elites' policies on states drawn from B, then evaluate each
        diversified agent as the learners are evaluated."""
        started = time.time()
        agents = [protocol.numpy_dict(e.state) for e in elites]
        result = diversify(self.config, agents, np.asarray(self.states), *self.spaces, self.rng)
        submissions = []
        for slot, (elite, state, policy, normalizer) in enumerate(
                zip(elites, result.states, result.policies, result.normalizers, strict=True)):
            evaluation = evaluate_policy(self.config, policy, normalizer, None, seed=self.config.seed_for("eval"))
            descriptor = None if evaluation.descriptor is None else [float(d) for d in evaluation.descriptor]
            suffix = str(slot) if self.deterministic_ids else uuid.uuid4().hex[:12]
            info = EliteInfo(id=f"d{self.phase}-{suffix}", fitness=evaluation.fitness, descriptor=descriptor,
                             origin="diversity", learner=None, step=elite.info.step, time=time.time())
            submissions.append(AgentSubmission(request_id=info.id, info=info, state=protocol.tensor_dict(state),
                                               parent=elite.info.id))
        return DiversifiedAgents(round_, elites, result, submissions, started)

    def record(self, phase: DiversifiedAgents, inserted: int, phases_due: int, skipped: int = 0,
               misattributed: int = 0) -> DiversifierStatus:
        """phases.csv and TensorBoard: what the phase did and how many of its agents the archive took."""
        result, ended = phase.result, time.time()
        grad_norm = float(np.mean(result.grad_norms)) if result.grad_norms else None  # over the phase's steps
        self.last_status = DiversifierStatus(
            phase=self.phase, round=phase.round, rounds_skipped=skipped, started_at=phase.started, ended_at=ended,
            agents=[e.info.id for e in phase.elites], logdet_before=result.logdet_before,
            logdet_after=result.logdet_after, submitted=len(phase.submissions), inserted=inserted,
            grad_norm=grad_norm, distance_after=result.distance_after, misattributed=misattributed)
        self.phases.write({
            "phase": self.phase, "round": phase.round, "rounds_skipped": skipped, "phases_due": phases_due,
            "started_at": f"{phase.started:.3f}", "ended_at": f"{ended:.3f}", "agents": len(phase.elites),
            "logdet_before": f"{result.logdet_before:.6f}", "logdet_after": f"{result.logdet_after:.6f}",
            "inserted": inserted, "det_after": f"{math.exp(result.logdet_after):.6g}",
            "grad_norm": "" if grad_norm is None else f"{grad_norm:.6g}",
            "distance_before": f"{result.distance_before:.6g}", "distance_after": f"{result.distance_after:.6g}"})
        self.phases.scalars({"diversifier/logdet_before": result.logdet_before,
                             "diversifier/det_after": math.exp(result.logdet_after),
                             "diversifier/grad_norm": grad_norm or 0.0,
                             "diversifier/action_distance_before": result.distance_before,
                             "diversifier/action_distance_after": result.distance_after,
                             "diversifier/logdet_after": result.logdet_after,
                             "diversifier/logdet_gain": result.logdet_after - result.logdet_before,
                             "diversifier/inserted": float(inserted)}, phase.round)
        self.phase += 1
        return self.last_status

    def close(self) -> None:
        self.phases.close()
