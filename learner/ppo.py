"""PPO learner for Gymnasium tasks: rollout, GAE, clipped update (no processes, no transport).

Reads like the paper's reward phase: ``train_iteration`` = rollout + update; ``evaluate`` =
10 deterministic episodes on separate envs with frozen normalisers. Every detail follows the
PPO reference implementation as CleanRL documents it (orthogonal init, state-independent
log-std, observation normalisation and return-based reward scaling, advantage normalisation
per minibatch, clipped value loss, global gradient clipping, linear learning-rate annealing),
plus bootstrapping of time-limit truncations.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
import torch

from pdo.config import RunConfig
from pdo.nets import CategoricalPolicy, GaussianPolicy, ValueNet

from .gae import compute_gae
from .losses import clipped_policy_loss, normalize_advantages, value_loss
from .normalization import ObservationNormalizer, RewardScaler


def make_vector_env(config: RunConfig, num_envs: int, seed: int) -> gym.vector.SyncVectorEnv:
    """Same-step autoreset, so the final observation of a truncated episode is at hand."""
    fns = [lambda: gym.make(config.env.id, **config.env.kwargs) for _ in range(num_envs)]
    env = gym.vector.SyncVectorEnv(fns, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    env.action_space.seed(seed)
    return env


def build_policy(config: RunConfig, obs_space: gym.Space, action_space: gym.Space, aux_value: bool = False):
    ppo = config.learner.ppo
    obs_dim = int(np.prod(obs_space.shape))
    if isinstance(action_space, gym.spaces.Discrete):
        return CategoricalPolicy(obs_dim, int(action_space.n), ppo.hidden_sizes, ppo.activation, aux_value)
    action_dim = int(np.prod(action_space.shape))
    return GaussianPolicy(obs_dim, action_dim, ppo.hidden_sizes, ppo.activation, ppo.init_log_std, aux_value)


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
        self.policy = build_policy(config, obs_space, action_space, aux_value=config.learner.algo == "ppg")
        self.value = ValueNet(int(np.prod(obs_space.shape)), ppo.hidden_sizes, ppo.activation)
        self.optimizer = torch.optim.Adam(
            [*self.policy.parameters(), *self.value.parameters()], lr=ppo.learning_rate, eps=1e-5
        )
        self.obs_normalizer = ObservationNormalizer(obs_space.shape, ppo.obs_clip, ppo.normalize_obs)
        self.reward_scaler = RewardScaler(
            config.env.num_envs, ppo.gamma, ppo.reward_clip, ppo.normalize_reward
        )
        self.env_steps = 0
        self.iteration = 0
        self._episode_return = np.zeros(config.env.num_envs)
        self._raw_obs, _ = self.envs.reset(seed=seed)

    # ------------------------------------------------------------------ acting

    def _act(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        dist = self.policy.distribution(obs)
        action = dist.sample()
        return action, dist.log_prob(action)

    def _env_action(self, action: torch.Tensor) -> np.ndarray:
        if self.discrete:
            return action.numpy()
        space = self.envs.single_action_space
        return np.clip(action.numpy(), space.low, space.high)

    @torch.no_grad()
    def collect_rollout(self) -> Rollout:
        ppo = self.config.learner.ppo
        steps, n = ppo.num_steps, self.config.env.num_envs
        obs_buf, raw_buf, act_buf, logp_buf, val_buf, rew_buf, done_buf = [], [], [], [], [], [], []
        finished: list[float] = []
        for _ in range(steps):
            obs = torch.as_tensor(self.obs_normalizer(self._raw_obs, update=True))
            action, logprob = self._act(obs)
            value = self.value(obs)
            next_raw, reward, terminated, truncated, info = self.envs.step(self._env_action(action))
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
            done_buf.append(torch.as_tensor(terminated, dtype=torch.float32))
            self._raw_obs = next_raw
        self.env_steps += steps * n
        next_value = self.value(torch.as_tensor(self.obs_normalizer(self._raw_obs)))
        values = torch.stack(val_buf)
        advantages, returns = compute_gae(
            torch.stack(rew_buf), values, torch.stack(done_buf), next_value, ppo.gamma, ppo.gae_lambda
        )
        return Rollout(
            torch.stack(obs_buf), torch.stack(act_buf), torch.stack(logp_buf), values, advantages, returns,
            np.stack(raw_buf), finished,
        )

    # ------------------------------------------------------------------ learning

    def _anneal(self) -> None:
        ppo = self.config.learner.ppo
        if ppo.anneal_lr:
            budget = self.config.budget.env_steps_per_learner
            frac = max(0.0, 1.0 - self.env_steps / budget)
            for group in self.optimizer.param_groups:
                group["lr"] = frac * ppo.learning_rate

    def update(self, rollout: Rollout) -> dict[str, float]:
        """Clipped PPO epochs over the rollout; returns the last epoch's mean statistics."""
        ppo = self.config.learner.ppo
        flat = {
            "obs": rollout.obs.flatten(0, 1),
            "actions": rollout.actions.flatten(0, 1),
            "logprobs": rollout.logprobs.flatten(0, 1),
            "values": rollout.values.flatten(0, 1),
            "advantages": rollout.advantages.flatten(0, 1),
            "returns": rollout.returns.flatten(0, 1),
        }
        size = flat["obs"].shape[0]
        generator = torch.Generator().manual_seed(int(self.rng.integers(2**63)))
        stats: dict[str, list[float]] = {"policy_loss": [], "value_loss": [], "entropy": [], "approx_kl": [],
                                         "clip_fraction": []}
        for _ in range(ppo.update_epochs):
            order = torch.randperm(size, generator=generator)
            for start in range(0, size, ppo.minibatch_size):
                idx = order[start : start + ppo.minibatch_size]
                dist = self.policy.distribution(flat["obs"][idx])
                advantages = flat["advantages"][idx]
                if ppo.norm_adv and len(idx) > 1:
                    advantages = normalize_advantages(advantages)
                pg = clipped_policy_loss(
                    dist.log_prob(flat["actions"][idx]), flat["logprobs"][idx], advantages, ppo.clip_coef
                )
                v_loss = value_loss(
                    self.value(flat["obs"][idx]), flat["values"][idx], flat["returns"][idx],
                    ppo.clip_coef if ppo.clip_vloss else None,
                )
                entropy = dist.entropy().mean()
                loss = pg.loss + ppo.vf_coef * v_loss - ppo.ent_coef * entropy
                self.optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(
                    [*self.policy.parameters(), *self.value.parameters()], ppo.max_grad_norm
                )
                self.optimizer.step()
                for key, value in (("policy_loss", pg.loss), ("value_loss", v_loss), ("entropy", entropy),
                                   ("approx_kl", pg.approx_kl), ("clip_fraction", pg.clip_fraction)):
                    stats[key].append(float(value.detach()))
            epoch_kl = np.mean(stats["approx_kl"][-max(1, size // ppo.minibatch_size) :])
            if ppo.target_kl is not None and epoch_kl > ppo.target_kl:
                break
        return {k: float(np.mean(v)) for k, v in stats.items()}

    def train_iteration(self) -> tuple[Rollout, dict[str, float]]:
        """One policy iteration: anneal, collect, update."""
        self._anneal()
        rollout = self.collect_rollout()
        stats = self.update(rollout)
        self.iteration += 1
        return rollout, stats

    # ------------------------------------------------------------------ evaluation

    @torch.no_grad()
    def evaluate(self, episodes: int | None = None, seed: int | None = None) -> float:
        """Mean return of deterministic episodes on a fresh env, normalisers frozen."""
        episodes = episodes or self.config.env.eval_episodes
        seed = self.seed + 10_000 if seed is None else seed
        env = gym.make(self.config.env.id, **self.config.env.kwargs)
        returns = []
        for episode in range(episodes):
            raw, _ = env.reset(seed=seed + episode)
            total, done = 0.0, False
            while not done:
                obs = torch.as_tensor(self.obs_normalizer(raw[None]))
                action = self.policy.deterministic_action(obs)[0]
                raw, reward, terminated, truncated, _ = env.step(self._env_action(action[None])[0])
                total += float(reward)
                done = terminated or truncated
            returns.append(total)
        env.close()
        return float(np.mean(returns))

    def close(self) -> None:
        self.envs.close()
