"""Stable-Baselines3 PPO set up with exactly our learner's hyperparameters (bench only)."""

from __future__ import annotations

import numpy as np
import torch

from pdo.config import RunConfig


def make_sb3(config: RunConfig, seed: int):
    """SB3 PPO + VecNormalize matching ``config.learner.ppo`` (network, batch, epochs, clipping,
    value clipping, annealed learning rate, observation and reward normalisation)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    ppo = config.learner.ppo
    env = make_vec_env(config.env.id, n_envs=config.env.num_envs, seed=seed, env_kwargs=config.env.kwargs)
    env = VecNormalize(env, norm_obs=ppo.normalize_obs, norm_reward=ppo.normalize_reward,
                       clip_obs=ppo.obs_clip, clip_reward=ppo.reward_clip, gamma=ppo.gamma)
    activation = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[ppo.activation]
    learning_rate = (lambda progress: progress * ppo.learning_rate) if ppo.anneal_lr else ppo.learning_rate
    return PPO(
        "MlpPolicy", env, n_steps=ppo.num_steps, batch_size=ppo.minibatch_size, n_epochs=ppo.update_epochs,
        learning_rate=learning_rate, gamma=ppo.gamma, gae_lambda=ppo.gae_lambda, clip_range=ppo.clip_coef,
        clip_range_vf=ppo.clip_coef if ppo.clip_vloss else None, ent_coef=ppo.ent_coef, vf_coef=ppo.vf_coef,
        max_grad_norm=ppo.max_grad_norm, normalize_advantage=ppo.norm_adv, target_kl=ppo.target_kl,
        policy_kwargs={"net_arch": {"pi": list(ppo.hidden_sizes), "vf": list(ppo.hidden_sizes)},
                       "activation_fn": activation, "log_std_init": ppo.init_log_std, "ortho_init": True},
        seed=seed, device="cpu", verbose=0,
    )


def evaluate_sb3(model, config: RunConfig, episodes: int, seed: int) -> float:
    """Deterministic episodes on a fresh env, observations normalised by frozen statistics."""
    import gymnasium as gym

    normalizer = model.get_env()
    env = gym.make(config.env.id, **config.env.kwargs)
    returns = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(normalizer.normalize_obs(obs[None]), deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(np.clip(action[0], env.action_space.low,
                                                                     env.action_space.high))
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    env.close()
    return float(np.mean(returns))
