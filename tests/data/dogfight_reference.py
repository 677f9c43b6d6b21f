"""Recorded dogfight episodes that pin the env's behaviour bit for bit (tests/test_dogfight_reference.py).

    python tests/data/dogfight_reference.py   # rewrites tests/data/dogfight_reference.npz

Rewrite it only when the behaviour is meant to change, and say so in the commit: the file is what
lets the env be made faster without changing a single bit of what it computes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pdo.envs.dogfight.env import DogfightEnv
from pdo.envs.dogfight.pilots import constant_bank_turn

FILE = Path(__file__).with_name("dogfight_reference.npz")
INFO_KEYS = ("eval_reward", "reward_eval", "reward_shaping", "red_locks_blue", "blue_locks_red",
             "red_lock_count", "blue_lock_count", "range_m", "ata_deg", "aa_deg", "reward_dense")


def _self_play_opponent(obs: np.ndarray) -> np.ndarray:
    """A fixed linear pilot for blue: exercises blue's own observation."""
    weights = np.linspace(-1.0, 1.0, 4 * obs.size).reshape(4, obs.size)
    return np.tanh(weights @ obs.astype(np.float64))


def episodes() -> dict[str, tuple[DogfightEnv, object, int]]:
    """name -> (env, red pilot, seed); the pilot maps (env, step, rng) to red's action."""
    turn = constant_bank_turn(6000.0)
    dense = {"w_attack": 1.0, "w_defend": 1.0, "w_boundary": 1.0, "offensive_start_share": 0.5}
    return {
        "random_vs_expert": (DogfightEnv(), lambda env, rng: rng.uniform(-1.0, 1.0, 4), 3),
        # recorded before the expert's wall guard, which this turn meets: without it, the same bits
        "turn_vs_expert": (DogfightEnv(max_steps=1200, expert={"wall_guard_m": 0.0}),
                           lambda env, rng: turn(env.kinematics()[0], rng), 5),
        "turn_vs_expert_wall_guard": (DogfightEnv(max_steps=1200),
                                      lambda env, rng: turn(env.kinematics()[0], rng), 5),
        "random_vs_expert_dense_offensive": (DogfightEnv(max_steps=600, **dense),
                                             lambda env, rng: rng.uniform(-1.0, 1.0, 4), 11),
        "random_vs_self_play": (DogfightEnv(opponent=_self_play_opponent, reward_mode="eval", max_steps=400),
                                lambda env, rng: rng.uniform(-1.0, 1.0, 4), 7),
    }


def play(name: str) -> dict[str, np.ndarray]:
    """Two episodes in a row from one env (the second after a plain reset): observations, rewards,
    ends and the step infos."""
    env, pilot, seed = episodes()[name]
    rng = np.random.default_rng(seed)
    obs_rows, rewards, ends, infos = [], [], [], {key: [] for key in INFO_KEYS}
    for episode in range(2):
        obs, _ = env.reset(seed=seed if episode == 0 else None)
        obs_rows.append(obs)
        done = False
        while not done:
            obs, reward, terminated, truncated, info = env.step(pilot(env, rng))
            obs_rows.append(obs)
            rewards.append(reward)
            for key in INFO_KEYS:
                infos[key].append(info[key])
            done = terminated or truncated
        ends.append((len(rewards), terminated, truncated, info["termination"], *info["descriptor"]))
    out = {"obs": np.asarray(obs_rows), "rewards": np.asarray(rewards, np.float64),
           "ends": np.asarray([[float(e[0]), float(e[1]), float(e[2]), e[4], e[5]] for e in ends]),
           "terminations": np.asarray([e[3] for e in ends])}
    out |= {f"info_{key}": np.asarray(values) for key, values in infos.items()}
    return out


def main() -> None:
    np.savez_compressed(FILE, **{f"{name}/{key}": value for name in episodes() for key, value in play(name).items()})
    print(f"wrote {FILE}")


if __name__ == "__main__":
    main()
