"""The DvD lockstep hub's logic, pure: messages and a clock in, messages out (no transport, no threads).

One minibatch step of the bandit methods (DvD, DSE-UCB, EDO-CS) as the authors' ``dse/server.py``
computes it, split so that no weights travel (docs/methods/dvd.md):

1. *gather observations*: every learner sends the raw observations of its next minibatch
   (``LockstepObs``). The step closes when every expected learner has sent, or
   ``gather_timeout_s`` after the first arrival; the learners present are its members.
2. the hub draws ``sample_size`` rows with replacement from the members' observations, with its
   own rng, and sends them with lambda (``LockstepStates``);
3. *gather outputs*: every member sends its actor's outputs on those rows, each through its own
   observation normaliser (``LockstepOutputs``); again until all or the timeout;
4. the hub computes d(-lambda det(beta K + (1 - beta) I)) / d(outputs) over the members that
   answered (:func:`pdo.algorithms.joint_diversity.joint_output_gradients`) and sends each its slice
   (``LockstepGrads``); a member that did not answer in time, or sent outputs that do not fit,
   is left out of the determinant and gets an empty reply.

Expected learners: the population's indices and any other learner heard from, except one not
heard from for ``stale_s`` (a learner that never came counts from the hub's start). A dead
learner is waited for (one timeout per step) until it goes stale; a restarted one rejoins with
the next observations it sends. The timeout is long (30 s by default) because the learners
meet at every step: one still collecting its rollout or evaluating holds the others, as the
authors' server does. Nothing waits for ever: the learners have their own, longer, timeout
and then step without the term.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from pdo.algorithms.joint_diversity import OUTPUT_NAMES, joint_output_gradients
from pdo.wire.protocol import LockstepGrads, LockstepObs, LockstepOutputs, LockstepStates, WireTensor, tensor_dict


@dataclass(frozen=True)
class HubSettings:
    obs_dim: int
    action_dim: int
    kernel: str = "w2"  # w2 (Gaussian actions) or jsd (discrete)
    beta: float = 0.99
    include_std: bool = False
    normalization: str = "per_state"
    population: int = 2
    sample_size: int = 256  # the authors' DSE sample size
    gather_timeout_s: float = 30.0
    stale_s: float = 60.0

    def __post_init__(self) -> None:
        if self.kernel not in OUTPUT_NAMES:
            raise ValueError(f"unknown kernel {self.kernel!r}")
        if self.sample_size < 1 or self.gather_timeout_s <= 0 or self.stale_s <= 0:
            raise ValueError("sample_size, gather_timeout_s and stale_s must be positive")


@dataclass(frozen=True)
class StepRecord:
    """One closed step, for lockstep.csv and the status."""

    step: int
    members: list[int]  # sent observations in time
    answered: list[int]  # sent fitting outputs in time: the determinant's population
    weight: float
    det: float | None
    gather_obs_s: float  # from the first observation to the states going out
    gather_outputs_s: float  # from the states going out to the gradients going out
    logdet: float | None = None
    action_distance: float | None = None  # mean pairwise distance of the members' actions on the states
    output_grad_norm: float | None = None  # of d(-lambda det) / d(outputs), all members
    #: the members' actor-gradient norms of their previous step, as they reported them with these
    #: observations (LockstepObs.grad_norms): the (1 - lambda) PPO term and the joint term; means over members
    reward_grad_norm: float | None = None
    diversity_grad_norm: float | None = None


@dataclass
class LockstepHub:
    settings: HubSettings
    rng: np.random.Generator
    started: float = 0.0  # the clock's reading at the hub's start
    weight: float = 0.0  # lambda, set by the bandit each round
    step: int = 0
    records: list[StepRecord] = field(default_factory=list)
    rejected: int = 0  # messages that did not fit (wrong shape, wrong step)
    _pending: dict[int, LockstepObs] = field(default_factory=dict)
    _last_seen: dict[int, float] = field(default_factory=dict)
    _opened: float | None = None  # first observation of the step being gathered
    _states_at: float | None = None  # set while outputs are being gathered
    _members: dict[int, int] = field(default_factory=dict)  # learner -> the seq its states answer
    _outputs: dict[int, dict[str, torch.Tensor]] = field(default_factory=dict)
    _step_weight: float = 0.0
    _gather_obs_s: float = 0.0
    _reported: dict[int, tuple[float, float] | None] = field(default_factory=dict)

    # ------------------------------------------------------------------ incoming

    def offer_obs(self, message: LockstepObs, now: float) -> bool:
        """Queue a learner's observations for the next step to open (its newest request wins)."""
        if message.obs.shape[1] != self.settings.obs_dim:
            self.rejected += 1
            return False
        self._last_seen[message.learner] = now
        self._pending[message.learner] = message
        if self._opened is None and self._states_at is None:
            self._opened = now
        return True

    def offer_outputs(self, message: LockstepOutputs, now: float) -> list[tuple[int, LockstepGrads]]:
        """Keep a member's outputs for the open step; a late or unfit one is answered at once, empty."""
        self._last_seen[message.learner] = now
        if self._states_at is None or message.step != self.step or message.learner not in self._members:
            self.rejected += 1
            return [(message.learner, LockstepGrads(step=message.step))]
        outputs = self._fitting(message)
        if outputs is None:
            self.rejected += 1
            return []  # it gets its empty reply when the step closes
        self._outputs[message.learner] = outputs
        return []

    def _fitting(self, message: LockstepOutputs) -> dict[str, torch.Tensor] | None:
        names = OUTPUT_NAMES[self.settings.kernel]
        shape = [self.settings.sample_size, self.settings.action_dim]
        if set(message.outputs) != set(names) or any(message.outputs[n].shape != shape for n in names):
            return None
        outputs = {n: torch.as_tensor(message.outputs[n].to_numpy()).to(torch.float64) for n in names}
        if self.settings.kernel == "w2" and bool((outputs["stds"] <= 0).any()):
            return None
        if self.settings.kernel == "jsd" and bool((outputs["probs"] < 0).any()):
            return None
        return outputs

    # ------------------------------------------------------------------ the clock

    def expected(self, now: float) -> set[int]:
        stale = self.settings.stale_s
        candidates = set(range(self.settings.population)) | set(self._last_seen)
        return {i for i in candidates if now - self._last_seen.get(i, self.started) <= stale}

    def poll(self, now: float) -> tuple[LockstepStates | None, list[tuple[int, LockstepGrads]]]:
        """What is due now: the states of a step that opens, or the gradients of one that closes."""
        if self._states_at is None:
            return self._open(now), []
        return None, self._close(now)

    def _open(self, now: float) -> LockstepStates | None:
        if not self._pending or self._opened is None:
            return None
        everyone = self.expected(now) <= set(self._pending)
        if not everyone and now - self._opened < self.settings.gather_timeout_s:
            return None
        members = sorted(self._pending)
        pool = np.concatenate([self._pending[i].obs.to_numpy() for i in members])
        states = pool[self.rng.integers(len(pool), size=self.settings.sample_size)]
        self._members = {i: self._pending[i].seq for i in members}
        self._reported = {i: self._pending[i].grad_norms for i in members}
        self._gather_obs_s = now - self._opened
        self._pending, self._opened, self._outputs = {}, None, {}
        self._states_at, self._step_weight = now, self.weight
        return LockstepStates(step=self.step, weight=self._step_weight, members=sorted(self._members.items()),
                              states=WireTensor.from_array(states.astype(np.float32)))

    def _close(self, now: float) -> list[tuple[int, LockstepGrads]]:
        assert self._states_at is not None
        if set(self._outputs) != set(self._members) and now - self._states_at < self.settings.gather_timeout_s:
            return []
        answered = sorted(self._outputs)
        det, grads, result = None, {}, None
        if len(answered) >= 2:
            s = self.settings
            result = joint_output_gradients(s.kernel, [self._outputs[i] for i in answered], s.beta, self._step_weight,
                                            include_std=s.include_std, normalization=s.normalization)
            det = result.det
            grads = {i: {k: v.to(torch.float32) for k, v in g.items()} for i, g in zip(answered, result.grads,
                                                                                      strict=True)}
        replies = [(i, LockstepGrads(step=self.step, det=det, members=answered,
                                     grads=tensor_dict(grads[i]) if i in grads else {}))
                   for i in sorted(self._members)]
        reported = [n for n in self._reported.values() if n is not None]
        self.records.append(StepRecord(
            self.step, sorted(self._members), answered, self._step_weight, det, self._gather_obs_s,
            now - self._states_at, logdet=None if result is None else result.logdet,
            action_distance=None if result is None else result.action_distance,
            output_grad_norm=None if result is None else result.grad_norm,
            reward_grad_norm=float(np.mean([r for r, _ in reported])) if reported else None,
            diversity_grad_norm=float(np.mean([d for _, d in reported])) if reported else None))
        self.step += 1
        self._states_at, self._members, self._outputs = None, {}, {}
        if self._pending:  # requests that came while this step ran open the next one
            self._opened = now
        return replies
