"""PPO learner for Gymnasium tasks: rollout, GAE, clipped update (no processes, no transport).

Reads like the paper's reward phase: ``train_iteration`` = rollout + update; ``evaluate`` =
10 deterministic episodes on separate envs with frozen normalisers. Every detail follows the
PPO reference implementation as CleanRL documents it (orthogonal init, state-independent
log-std, observation normalisation and return-based reward scaling, advantage normalisation
per minibatch, clipped value loss, global gradient clipping, linear learning-rate annealing),
plus bootstrapping of time-limit truncations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
import torch

from pdo.agent.evaluation import Evaluation, env_action, evaluate_policy
from pdo.agent.nets import ValueNet, project_log_std_after_steps
from pdo.agent.normalization import ObservationNormalizer, RewardScaler
from pdo.agent.policy import build_policy
from pdo.config import RunConfig
from pdo.records.cpu_clock import CpuClock

from .batches import minibatches
from .compiled import CompiledOrEager
from .gae import compute_gae
from .gradients import clip_grad_norm
from .log_std_bound import log_std_bound
from .losses import clipped_policy_loss, normalize_advantages, value_loss

DIAGNOSTICS = ("policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction")
#: per iteration, the gradient norm of each term of the loss on one minibatch (PPOLearner._grad_norms)
GRAD_NORMS = ("grad_norm_policy", "grad_norm_value", "grad_norm_entropy")


class StepInfoDropped(gym.Wrapper):
    """Training reads no step info (the vector env adds ``final_obs`` itself), and merging every
    env's info dict into the vector env's dicts costs the dogfight about 15% of its vector env's
    rate (bench/dogfight_vector.py, docs/benchmarks.md)."""

    def step(self, action):
        obs, reward, terminated, truncated, _ = self.env.step(action)
        return obs, reward, terminated, truncated, {}


def make_vector_env(config: RunConfig, num_envs: int, seed: int) -> gym.vector.SyncVectorEnv:
    """Same-step autoreset, so the final observation of a truncated episode is at hand."""
    fns = [lambda: StepInfoDropped(gym.make(config.env.id, **config.env.kwargs)) for _ in range(num_envs)]
    env = gym.vector.SyncVectorEnv(fns, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    env.action_space.seed(seed)
    return env


@dataclass
class Rollout:
    """One iteration's data, time-major ``(T, N, ...)``."""

    obs: torch.Tensor
    actions: torch.Tensor
    logprobs: torch.Tensor
    values: torch.Tensor
    advantages: torch.Tensor
    returns: torch.Tensor
    raw_obs: np.ndarray  # unnormalised, for the diversifier's state samples
    episode_returns: list[float] = field(default_factory=list)

    def flat(self) -> dict[str, torch.Tensor]:
        """The training tensors with time and env dims merged."""
        names = ("obs", "actions", "logprobs", "values", "advantages", "returns")
        return {name: getattr(self, name).flatten(0, 1) for name in names}


class PPOLearner:
    """One reward learner: its envs, networks, optimiser, normalisers and counters."""

    def __init__(self, config: RunConfig, seed: int) -> None:
        self.config, self.seed = config, seed
        ppo = config.learner.ppo
        torch.manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        self.envs = make_vector_env(config, config.env.num_envs, seed)
        obs_space, action_space = self.envs.single_observation_space, self.envs.single_action_space
        self.discrete = isinstance(action_space, gym.spaces.Discrete)
        self.policy = build_policy(config, obs_space, action_space, aux_value=config.learner.phasic)
        self.value = ValueNet(int(np.prod(obs_space.shape)), ppo.hidden_sizes, ppo.activation)
        self._parameters = [*self.policy.parameters(), *self.value.parameters()]
        # clipped as one vector (CleanRL) or each network on its own (the authors' pbrl), see _step
        self._clip_groups = ([list(self.policy.parameters()), list(self.value.parameters())]
                             if ppo.clip_grad_per_network else [self._parameters])
        # fused Adam: one kernel for all tensors; on CPU the per-tensor loop costs a fifth of the update
        self.optimizer = torch.optim.Adam(self._parameters, lr=ppo.learning_rate, eps=ppo.adam_eps, fused=True,
                                          weight_decay=ppo.weight_decay)
        project_log_std_after_steps(self.optimizer, self.policy)  # max_log_std, after each step (pdo/agent/nets.py)
        # the minibatch loss, through torch.compile when the config asks (learner/compiled.py)
        self._minibatch_loss = CompiledOrEager(self._ppo_loss, ppo.compile)
        self.obs_normalizer = ObservationNormalizer(obs_space.shape, ppo.obs_clip, ppo.normalize_obs)
        self.reward_scaler = RewardScaler(
            config.env.num_envs, ppo.gamma, ppo.reward_clip, ppo.normalize_reward
        )
        self.env_steps = 0
        self.cpu = CpuClock()  # thread CPU per part, in progress.csv (bench/run_efficiency.py)
        self.iteration = 0
        self._episode_return = np.zeros(config.env.num_envs)
        self._raw_obs, _ = self.envs.reset(seed=seed)
        #: the DvD methods' lockstep (learner/joint_term.py), attached by the worker; None: plain steps
        self.joint_term = None

    # ------------------------------------------------------------------ acting

    def _env_action(self, action: torch.Tensor) -> np.ndarray:
        return env_action(action, self.envs.single_action_space)

    @torch.no_grad()
    def collect_rollout(self) -> Rollout:
        ppo = self.config.learner.ppo
        steps, n = ppo.num_steps, self.config.env.num_envs
        obs_buf, raw_buf, act_buf, logp_buf, val_buf, rew_buf, done_buf = [], [], [], [], [], [], []
        finished: list[float] = []
        clock = self.cpu
        started = clock.now()
        for _ in range(steps):
            obs = torch.as_tensor(self.obs_normalizer(self._raw_obs, update=True))
            since = clock.now()
            action, logprob = self.policy.sample(obs)
            value = self.value(obs)
            env_action = self._env_action(action)
            since = clock.charge("policy", since)
            next_raw, reward, terminated, truncated, info = self.envs.step(env_action)
            clock.charge("env", since)
            self._episode_return += reward
            ended = terminated | truncated
            scaled = torch.as_tensor(self.reward_scaler(reward, ended))
            if truncated.any():  # bootstrap time-limit endings with V(final obs)
                final = np.stack([info["final_obs"][i] for i in np.flatnonzero(truncated)])
                final_value = self.value(torch.as_tensor(self.obs_normalizer(final)))
                scaled[torch.as_tensor(truncated)] += ppo.gamma * final_value
            finished += self._episode_return[ended].tolist()
            self._episode_return[ended] = 0.0
            obs_buf.append(obs)
            raw_buf.append(np.asarray(self._raw_obs, np.float32))
            act_buf.append(action)
            logp_buf.append(logprob)
            val_buf.append(value)
            rew_buf.append(scaled)
            # the trace stops at every ending; truncations got their one bootstrap above
            done_buf.append(torch.as_tensor(ended, dtype=torch.float32))
            self._raw_obs = next_raw
        self.env_steps += steps * n
        next_value = self.value(torch.as_tensor(self.obs_normalizer(self._raw_obs)))
        values = torch.stack(val_buf)
        advantages, returns = compute_gae(
            torch.stack(rew_buf), values, torch.stack(done_buf), next_value, ppo.gamma, ppo.gae_lambda
        )
        clock.charge("rollout", started)
        return Rollout(
            torch.stack(obs_buf), torch.stack(act_buf), torch.stack(logp_buf), values, advantages, returns,
            np.stack(raw_buf), finished,
        )

    # ------------------------------------------------------------------ learning

    def _anneal(self) -> None:
        ppo = self.config.learner.ppo
        bound = log_std_bound(ppo, self.env_steps, self.config.budget.env_steps_per_learner)
        if bound is not None and hasattr(self.policy, "project_log_std_"):
            self.policy.max_log_std = bound  # the projection after each step reads it (pdo/agent/nets.py)
            self.policy.project_log_std_()
        if ppo.anneal_lr:
            budget = self.config.budget.env_steps_per_learner
            frac = max(0.0, 1.0 - self.env_steps / budget)
            for group in self.optimizer.param_groups:
                group["lr"] = frac * ppo.learning_rate

    def state_replaced(self) -> None:
        """Hook after a loaded state (exploitation, resume): drop what belonged to the old one (PPO: nothing)."""

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        """Every optimiser whose state is part of the learner state, by state-dict prefix."""
        return {"optim": self.optimizer}

    def _generator(self) -> torch.Generator:
        """Minibatch order from the learner's own (state-carried) numpy generator."""
        return torch.Generator().manual_seed(int(self.rng.integers(2**63)))

    def _policy_terms(self, batch: dict[str, torch.Tensor], diagnose: bool):
        """The clipped objective (with its diagnostics when asked) and the mean entropy of one minibatch."""
        ppo = self.config.learner.ppo
        logprobs, entropy = self.policy.evaluate_actions(batch["obs"], batch["actions"])
        advantages = batch["advantages"]
        if ppo.norm_adv and len(advantages) > 1:
            advantages = normalize_advantages(advantages)
        return clipped_policy_loss(logprobs, batch["logprobs"], advantages, ppo.clip_coef, diagnose), entropy.mean()

    def _ppo_loss(
        self, batch: dict[str, torch.Tensor], with_value: bool = True, diagnose: bool = True
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The clipped objective (plus value loss) of one minibatch, and its diagnostics when asked."""
        ppo = self.config.learner.ppo
        pg, entropy = self._policy_terms(batch, diagnose)
        loss = pg.loss - ppo.ent_coef * entropy
        v_loss = torch.zeros(())
        if with_value:
            v_loss = self._value_loss(batch)
            loss = loss + ppo.vf_coef * v_loss
        if not diagnose:
            return loss, None
        diagnostics = torch.stack([pg.loss.detach(), v_loss.detach(), entropy.detach(), pg.approx_kl,
                                   pg.clip_fraction])
        return loss, diagnostics

    def _value_loss(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        ppo = self.config.learner.ppo
        clip = ppo.clip_coef if ppo.clip_vloss else None
        return value_loss(self.value(batch["obs"]), batch["values"], batch["returns"], clip)

    def _grad_norms(self, batch: dict[str, torch.Tensor], value_coef: float) -> dict[str, float]:
        """The L2 norm of the gradient of each term of the loss as it enters the minimised loss (the
        clipped objective, ``value_coef`` times the value loss, ``-ent_coef`` times the entropy) on
        ``batch``, before clipping, at the current parameters (eager, whatever ``compile`` says).

        Measured with ``torch.autograd.grad``: no parameter's ``.grad``, no optimiser state and
        no random stream changes, so the update stays what it is without the measurement. The
        extra terms of DDES and the DvD lockstep are not among them. Costs one forward and
        about one backward of a minibatch."""
        ppo = self.config.learner.ppo
        pg, entropy = self._policy_terms(batch, diagnose=False)
        policy, value = list(self.policy.parameters()), list(self.value.parameters())
        terms = (("grad_norm_policy", pg.loss, policy), ("grad_norm_entropy", -ppo.ent_coef * entropy, policy),
                 ("grad_norm_value", value_coef * self._value_loss(batch), value))
        norms = {}
        for index, (name, term, parameters) in enumerate(terms):
            grads = torch.autograd.grad(term, parameters, retain_graph=index == 0, allow_unused=True)
            norms[name] = math.sqrt(sum(float(g.square().sum()) for g in grads if g is not None))
        return norms

    def mean_log_std(self, obs: torch.Tensor | None = None) -> float | None:
        """The policy's mean log std, over ``obs`` where it depends on the state (None for a categorical
        policy, which has none)."""
        if self.discrete:
            return None
        with torch.no_grad():
            return float(self.policy.log_std_at(obs).mean() if obs is not None else self.policy.log_std.mean())

    def _clip(self) -> None:
        for group in self._clip_groups:
            clip_grad_norm(group, self.config.learner.ppo.max_grad_norm)

    def _step(self, loss: torch.Tensor, optimizer: torch.optim.Optimizer | None = None) -> None:
        optimizer = optimizer or self.optimizer
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self._clip()
        optimizer.step()

    def _policy_step(self, loss: torch.Tensor, batch: dict[str, torch.Tensor]) -> None:
        """A step of the clipped objective: plain, or in the DvD lockstep with the joint term."""
        if self.joint_term is None:
            self._step(loss)
            return
        self.joint_term.minibatch_step(loss, batch["raw_obs"].numpy(), self.policy, self.obs_normalizer,
                                       self.optimizer, self._clip)

    def _training_data(self, rollout: Rollout) -> dict[str, torch.Tensor]:
        data = rollout.flat()
        if self.joint_term is not None:  # the hub draws the shared states from raw observations
            data["raw_obs"] = torch.as_tensor(rollout.raw_obs).flatten(0, 1)
        return data

    def update(self, rollout: Rollout) -> dict[str, float]:
        """Clipped PPO epochs over the rollout.

        Diagnostics (and the ``target_kl`` early stop) come from the last minibatch of each
        epoch, as in CleanRL; returns those of the last epoch, the gradient norms of the loss's
        terms on the last minibatch after the update (:data:`GRAD_NORMS`) and the policy's mean
        log std after the update (``log_std``, Gaussian policies only).
        """
        ppo = self.config.learner.ppo
        data, generator = self._training_data(rollout), self._generator()
        last = math.ceil(len(data["obs"]) / ppo.minibatch_size) - 1
        diagnostics = torch.zeros(len(DIAGNOSTICS))
        for _ in range(ppo.update_epochs):
            for index, batch in enumerate(minibatches(data, ppo.minibatch_size, generator)):
                loss, measured = self._minibatch_loss(batch, diagnose=index == last)
                self._policy_step(loss, batch)
                diagnostics = measured if measured is not None else diagnostics
            if ppo.target_kl is not None and diagnostics[3] > ppo.target_kl:
                break
        stats = dict(zip(DIAGNOSTICS, diagnostics.tolist(), strict=True))
        joint = {} if self.joint_term is None else self.joint_term.counters.take_norms()  # issue 25's diagnostic
        return stats | self._iteration_measures(batch, ppo.vf_coef) | joint

    def _iteration_measures(self, batch: dict[str, torch.Tensor], value_coef: float) -> dict[str, float]:
        """What every update reports besides its diagnostics: gradient norms on ``batch``, the mean log std."""
        measures = self._grad_norms(batch, value_coef)
        log_std = self.mean_log_std(batch["obs"])
        return measures if log_std is None else measures | {"log_std": log_std}

    def train_iteration(self) -> tuple[Rollout, dict[str, float]]:
        """One policy iteration: anneal, collect, update."""
        self._anneal()
        rollout = self.collect_rollout()
        since = self.cpu.now()
        stats = self.update(rollout)
        self.cpu.charge("update", since)
        self.iteration += 1
        return rollout, stats

    # ------------------------------------------------------------------ evaluation

    def evaluate(self, episodes: int | None = None, seed: int | None = None) -> Evaluation:
        """The paper's evaluation of this learner's current policy (see :func:`evaluate_policy`).

        The default seeds are the run's evaluation seeds, shared by every learner and the
        diversifier, so that archive comparisons are between policies, not between luck."""
        seed = self.config.seed_for("eval") if seed is None else seed
        since = self.cpu.now()
        try:
            return evaluate_policy(self.config, self.policy, self.obs_normalizer, episodes, seed)
        finally:
            self.cpu.charge("eval", since)

    def close(self) -> None:
        self.envs.close()
