"""Phasic Policy Gradient (Cobbe et al. 2021), the paper's base learner on MuJoCo.

Policy phase (every iteration): ``epoch_pi`` epochs of the clipped objective on the policy
network, then ``epoch_vf`` epochs of value regression on the separate value network. Every
``n_pi`` iterations, an auxiliary phase over all the states of those iterations: ``epoch_aux``
epochs of the joint loss (distil the returns into the policy's auxiliary value head while a
behaviour-cloning KL to the pre-phase policy holds the policy in place) plus further value
regression. The auxiliary phase has its own Adam (``aux_learning_rate``).
"""

from __future__ import annotations

import math

import torch

from pdo.agent.nets import project_log_std_after_steps
from pdo.config import RunConfig

from .batches import minibatches
from .losses import ppg_aux_loss
from .ppo import DIAGNOSTICS, PPOLearner, Rollout

AUX_DIAGNOSTICS = ("aux_value_loss", "aux_kl")


def policy_outputs(policy, obs: torch.Tensor):
    """What the KL needs: ``(mean, std)`` or probabilities."""
    return policy(obs)


def policy_kl(old, new, discrete: bool) -> torch.Tensor:
    """KL(old || new) per state, closed form for diagonal Gaussians or categoricals."""
    if discrete:
        old_log, new_log = old.clamp_min(1e-12).log(), new.clamp_min(1e-12).log()
        return (old * (old_log - new_log)).sum(-1)
    (old_mean, old_std), (new_mean, new_std) = old, new
    ratio = (old_std / new_std).square()
    return 0.5 * (ratio + ((old_mean - new_mean) / new_std).square() - 1.0 - ratio.log()).sum(-1)


class PPGLearner(PPOLearner):
    def __init__(self, config: RunConfig, seed: int) -> None:
        super().__init__(config, seed)
        ppg = config.learner.ppg
        self.aux_optimizer = torch.optim.Adam(
            self._parameters, lr=ppg.aux_learning_rate, eps=config.learner.ppo.adam_eps, fused=True
        )
        project_log_std_after_steps(self.aux_optimizer, self.policy)  # its steps move the log std too
        self._aux_obs: list[torch.Tensor] = []
        self._aux_returns: list[torch.Tensor] = []

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return {"optim": self.optimizer, "aux_optim": self.aux_optimizer}

    def state_replaced(self) -> None:
        """Called by :func:`~pdo.learner.state.load_learner_state`: the buffered states and returns
        were normalised by the replaced statistics, so the next auxiliary phase must not use them."""
        self._aux_obs, self._aux_returns = [], []

    def update(self, rollout: Rollout) -> dict[str, float]:
        ppo, ppg = self.config.learner.ppo, self.config.learner.ppg
        data, generator = self._training_data(rollout), self._generator()
        last = math.ceil(len(data["obs"]) / ppo.minibatch_size) - 1
        diagnostics = torch.zeros(len(DIAGNOSTICS))
        for _ in range(ppg.epoch_pi):
            for index, batch in enumerate(minibatches(data, ppo.minibatch_size, generator)):
                loss, measured = self._minibatch_loss(batch, with_value=False, diagnose=index == last)
                self._policy_step(loss, batch)
                diagnostics = measured if measured is not None else diagnostics
        policy_batch = batch
        for _ in range(ppg.epoch_vf):
            for batch in minibatches(data, ppo.minibatch_size, generator):
                value_loss = self._value_loss(batch)
                self._step(value_loss)
        diagnostics[1] = value_loss.detach()
        stats = dict(zip(DIAGNOSTICS, diagnostics.tolist(), strict=True))
        self._aux_obs.append(data["obs"])
        self._aux_returns.append(data["returns"])
        if (self.iteration + 1) % ppg.n_pi == 0:
            stats.update(self.auxiliary_phase())
        # on the policy phase's last minibatch, after the whole update; the value phase minimises
        # the value loss unweighted
        joint = {} if self.joint_term is None else self.joint_term.counters.take_norms()  # issue 25's diagnostic
        return stats | self._iteration_measures(policy_batch, value_coef=1.0) | joint

    def auxiliary_phase(self) -> dict[str, float]:
        """Distil value into the policy network under a behaviour-cloning constraint."""
        ppg = self.config.learner.ppg
        data = {"obs": torch.cat(self._aux_obs), "returns": torch.cat(self._aux_returns)}
        self._aux_obs, self._aux_returns = [], []
        with torch.no_grad():
            old = policy_outputs(self.policy, data["obs"])
        data.update({"old": old} if self.discrete else {"old_mean": old[0], "old_std": old[1]})
        generator = self._generator()
        aux_value, kl = torch.zeros(()), torch.zeros(())
        for _ in range(ppg.epoch_aux):
            for batch in minibatches(data, ppg.aux_minibatch_size, generator):
                new = policy_outputs(self.policy, batch["obs"])
                old_batch = batch["old"] if self.discrete else (batch["old_mean"], batch["old_std"])
                kl = policy_kl(old_batch, new, self.discrete).mean()
                predicted = self.policy.aux_value(batch["obs"])
                joint = ppg_aux_loss(predicted, batch["returns"], kl, ppg.beta_clone)
                aux_value = 0.5 * (predicted.detach() - batch["returns"]).square().mean()
                value = 0.5 * (self.value(batch["obs"]) - batch["returns"]).square().mean()
                self._step(joint + value, self.aux_optimizer)
        return {"aux_value_loss": float(aux_value.detach()), "aux_kl": float(kl.detach())}
