"""Can the learner's policy network fly like the expert? A capacity check, not a training method.

    python bench/dogfight_clone_capacity.py [--episodes 30] [--los-direction]

Behaviour cloning of the expert flying red (the paper's text rules it out as a way to train; here
it only asks whether the learner's network, an MLP 128 x 128 tanh on normalised observations, can
represent a pilot that holds locks at all). The expert's actions are recorded along flights on
which a little noise (std 0.15) is executed, so that the clone also sees states off the expert's
own path (DART); the clone is then flown deterministically from the evaluation's seeded starts.
If it locks about as often as the expert, the network and the observation are not what keeps a
learner from fighting (issue 24).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from pdo.envs.dogfight.env import DogfightEnv
from pdo.envs.dogfight.expert import ExpertParams, expert_action


def _expert(env: DogfightEnv, rng: np.random.Generator) -> np.ndarray:
    return np.asarray(expert_action(env.engagement, rng, env.arena.floor_m, env.arena.ceiling_m, ExpertParams(),
                                    env.arena.half_width_m), np.float32)


def expert_data(episodes: int, los_direction: bool, noise_std: float = 0.15) -> tuple[torch.Tensor, torch.Tensor]:
    observations, actions = [], []
    for episode in range(episodes):
        env = DogfightEnv(reward_mode="eval", los_direction=los_direction, offensive_start_share=0.25)
        obs, _ = env.reset(seed=50 + episode)
        rng, noise, done = np.random.default_rng(episode), np.random.default_rng(99 + episode), False
        while not done:
            action = _expert(env, rng)
            observations.append(obs)
            actions.append(action)
            obs, _, terminated, truncated, _ = env.step(np.clip(action + noise_std * noise.standard_normal(4), -1, 1))
            done = terminated or truncated
    return torch.as_tensor(np.array(observations)), torch.as_tensor(np.array(actions))


def fit(x: torch.Tensor, y: torch.Tensor, epochs: int = 30, seed: int = 0):
    torch.manual_seed(seed)
    mean, std = x.mean(0), x.std(0) + 1e-6
    net = torch.nn.Sequential(torch.nn.Linear(x.shape[1], 128), torch.nn.Tanh(), torch.nn.Linear(128, 128),
                              torch.nn.Tanh(), torch.nn.Linear(128, y.shape[1]))
    optimizer = torch.optim.Adam(net.parameters(), 1e-3)
    xn = ((x - mean) / std).clamp(-10, 10)
    for _ in range(epochs):
        order = torch.randperm(len(x))
        for start in range(0, len(x), 256):
            batch = order[start:start + 256]
            loss = (net(xn[batch]).clamp(-1, 1) - y[batch]).square().mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    with torch.no_grad():
        mse = float((net(xn).clamp(-1, 1) - y).square().mean())

    def policy(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return net(((torch.as_tensor(obs) - mean) / std).clamp(-10, 10)).clamp(-1, 1).numpy()

    return policy, mse


def fly(policy, episodes: int, los_direction: bool) -> dict:
    red, blue, returns, exits = [], [], [], 0
    for episode in range(episodes):
        env = DogfightEnv(reward_mode="eval", los_direction=los_direction)
        obs, _ = env.reset(seed=1000 + episode)
        total, done, info = 0.0, False, {}
        while not done:
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            total += reward
            done = terminated or truncated
        red.append(info["red_lock_count"])
        blue.append(info["blue_lock_count"])
        returns.append(total)
        exits += info.get("termination") == "red_out_of_bounds"
    return {"red_locks": np.mean(red), "blue_locks": np.mean(blue), "return": np.mean(returns), "exits": exits}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=30, help="expert flights to clone (3000 steps each)")
    parser.add_argument("--eval-episodes", type=int, default=8)
    parser.add_argument("--los-direction", action="store_true", help="observe the unit line of sight too")
    args = parser.parse_args()
    torch.set_num_threads(1)
    started = time.perf_counter()
    x, y = expert_data(args.episodes, args.los_direction)
    policy, mse = fit(x, y)
    flown = fly(policy, args.eval_episodes, args.los_direction)
    print(f"observation {x.shape[1]} floats, {len(x)} expert steps; fit MSE {mse:.4f} against the actions' "
          f"variance {float(y.var(0).mean()):.4f}")
    print(f"the clone over {args.eval_episodes} evaluation starts: red locks {flown['red_locks']:.1f}, blue locks "
          f"{flown['blue_locks']:.1f}, eval return {flown['return']:.1f}, red exits {flown['exits']} "
          f"({time.perf_counter() - started:.0f} s)")


if __name__ == "__main__":
    main()
