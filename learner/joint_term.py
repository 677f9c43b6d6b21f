"""A learner's side of the DvD lockstep: one exchange with the hub per minibatch step.

``PPOLearner.update`` calls :meth:`JointTerm.minibatch_step` in place of its plain step when
the run's method is a bandit method (DvD, DSE-UCB, EDO-CS). The step's loss is the authors'
``(1 - lambda) * (vf_coef * L_V - L_clip - ent_coef * H)`` plus the gradient of
``-lambda * det(beta K + (1 - beta) I)`` that the hub sends for this learner's actor outputs on
the step's shared states (``pdo/algorithms/lockstep.py``). If the hub does not answer within
``timeout_s``, the learner steps on its own PPO term (scaled by the last lambda it knew) and
counts the step as missed: the lockstep never stalls a learner for ever.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from pdo.algorithms.joint_diversity import apply_output_gradient
from pdo.wire.bus import Inbox
from pdo.wire.protocol import LockstepGrads, LockstepObs, LockstepOutputs, LockstepStates, WireTensor, tensor_dict
from pdo.wire.wiring import Ports

log = logging.getLogger(__name__)


def wait_for(inbox: Inbox, accept: Callable[[object], bool], timeout: float):
    """The first message of ``inbox`` that ``accept`` takes, within ``timeout`` s (others are dropped)."""
    deadline = time.monotonic() + timeout
    pause = 2e-5
    while True:
        for message in inbox.drain():
            if accept(message):
                return message
        if time.monotonic() >= deadline:
            return None
        time.sleep(pause)
        pause = min(pause * 2, 1e-3)  # answers usually come within a millisecond: poll fast first


@dataclass
class LockstepCounters:
    steps: int = 0
    missed: int = 0  # stepped without the joint term
    wait_s: float = 0.0  # waiting for states and gradients
    # issue 25's diagnostic since the last take_norms: actor-gradient norms of the two terms as stepped
    reward_norm_sum: float = 0.0
    diversity_norm_sum: float = 0.0
    norm_steps: int = 0

    def take_norms(self) -> dict[str, float]:
        """Means since the last call of |(1 - lambda) grad L_PPO| and |grad of the joint term| over the actor."""
        if self.norm_steps == 0:
            return {}
        reward, diversity = self.reward_norm_sum / self.norm_steps, self.diversity_norm_sum / self.norm_steps
        self.reward_norm_sum = self.diversity_norm_sum = 0.0
        self.norm_steps = 0
        return {"joint_reward_grad_norm": reward, "joint_diversity_grad_norm": diversity,
                "joint_grad_ratio": diversity / reward if reward > 0 else float("nan")}


def _norm(tensors) -> float:
    return math.sqrt(sum(float(t.square().sum()) for t in tensors))


class JointTerm:
    def __init__(self, ports: Ports, index: int, kernel: str, timeout_s: float = 10.0) -> None:
        self.ports, self.index, self.kernel, self.timeout_s = ports, index, kernel, timeout_s
        self.weight = 0.0  # the last lambda the hub sent
        self.counters = LockstepCounters()
        self._seq = 0
        self._last_norms: tuple[float, float] | None = None  # sent with the next observations

    def _states(self, raw_obs: np.ndarray) -> LockstepStates | None:
        seq, self._seq = self._seq, self._seq + 1
        self.ports.obs.put(LockstepObs(learner=self.index, seq=seq, obs=WireTensor.from_array(
            np.asarray(raw_obs, np.float32)), grad_norms=self._last_norms))
        return wait_for(self.ports.states, lambda m: (self.index, seq) in m.members, self.timeout_s)

    def _grads(self, step: int, outputs: dict[str, torch.Tensor]) -> LockstepGrads | None:
        self.ports.outputs.put(LockstepOutputs(learner=self.index, step=step, outputs=tensor_dict(
            {k: v.detach().to(torch.float32) for k, v in outputs.items()})))
        return wait_for(self.ports.grads, lambda m: m.step == step, self.timeout_s)

    def outputs(self, policy: torch.nn.Module, obs: torch.Tensor) -> dict[str, torch.Tensor]:
        """What the kernel reads of the actor, with the graph kept (means and stds, or probs)."""
        if self.kernel == "jsd":
            return {"probs": policy(obs)}
        mean, std = policy(obs)
        return {"means": mean, "stds": std.expand_as(mean)}

    def minibatch_step(self, loss: torch.Tensor, raw_obs: np.ndarray, policy: torch.nn.Module,
                       normalize: Callable[[np.ndarray], np.ndarray], optimizer: torch.optim.Optimizer,
                       clip: Callable[[], None]) -> None:
        """Exchange with the hub, then one optimiser step on (1 - lambda) * loss plus the joint term."""
        started = time.monotonic()
        states = self._states(raw_obs)
        waited = time.monotonic() - started
        grads = outputs = None
        if states is not None:
            self.weight = states.weight
            outputs = self.outputs(policy, torch.as_tensor(normalize(states.states.to_numpy())))
            sent = time.monotonic()
            reply = self._grads(states.step, outputs)
            waited += time.monotonic() - sent
            grads = None if reply is None else {k: torch.as_tensor(v.to_numpy()) for k, v in reply.grads.items()}
        optimizer.zero_grad(set_to_none=True)
        ((1.0 - self.weight) * loss).backward()
        actor = list(policy.parameters())
        reward_grads = [torch.zeros_like(p) if p.grad is None else p.grad.clone() for p in actor]
        diversity = 0.0
        if grads:
            apply_output_gradient(outputs, grads)
            # the joint term's share of .grad, by linearity
            diversity = _norm([g if p.grad is None else p.grad - g for p, g in zip(actor, reward_grads, strict=True)])
        self._last_norms = (_norm(reward_grads), diversity)
        self.counters.reward_norm_sum += self._last_norms[0]
        self.counters.diversity_norm_sum += diversity
        self.counters.norm_steps += 1
        clip()
        optimizer.step()
        self.counters.steps += 1
        self.counters.wait_s += waited
        if grads is None:
            self.counters.missed += 1
            log.debug("learner %d: lockstep step without the joint term", self.index)
