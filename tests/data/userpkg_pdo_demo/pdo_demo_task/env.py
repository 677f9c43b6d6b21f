"""A one-dimensional reach: move a point towards 0.5; 16 steps an episode (the registered limit)."""

import gymnasium as gym
import numpy as np

TARGET = 0.5


class ReachEnv(gym.Env):
    observation_space = gym.spaces.Box(-10.0, 10.0, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.position = float(self.np_random.uniform(-0.1, 0.1))
        return self._obs(), {"position": self.position}

    def step(self, action):
        self.position = float(np.clip(self.position + 0.1 * float(np.asarray(action).ravel()[0]), -10.0, 10.0))
        return self._obs(), -abs(self.position - TARGET), False, False, {"position": self.position}

    def _obs(self) -> np.ndarray:
        return np.array([self.position, TARGET], np.float32)
