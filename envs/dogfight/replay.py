"""``pdo-dogfight-replay``: fly one recorded episode and write its 3-D picture and Tacview file.

    pdo-dogfight-replay --red level --seed 3 --out runs/replay

Red is a scripted pilot (``level``, ``turn`` or ``random``); blue is the expert.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from .env import DogfightEnv
from .pilots import constant_bank_turn, straight_and_level, uniform_random
from .recording import EpisodeRecording, plot_trajectories, to_acmi


def fly(red: str, seed: int, max_steps: int) -> EpisodeRecording:
    env = DogfightEnv(record=True, max_steps=max_steps, reward_mode="eval", half_width_m=100_000.0)
    env.reset(seed=seed)
    altitude = env.kinematics()[0].altitude
    pilot = {"level": straight_and_level(altitude), "turn": constant_bank_turn(altitude),
             "random": uniform_random}[red]
    rng, done = np.random.default_rng(seed), False
    while not done:
        _, _, terminated, truncated, _ = env.step(pilot(env.kinematics()[0], rng))
        done = terminated or truncated
    return env.recording


EPILOG = """\
Red is a scripted pilot (level, turn or random); blue is the expert.

example:
  pdo dogfight-replay --red level --seed 3 --out runs/replay"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``pdo dogfight-replay``."""
    parser.epilog = EPILOG
    parser.add_argument("--red", choices=["level", "turn", "random"], default="turn",
                        help="red's scripted pilot (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed (default: %(default)s)")
    parser.add_argument("--max-steps", type=int, default=1200, help="episode length limit (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=Path("runs/replay"), help="output folder (default: %(default)s)")


def command(args: argparse.Namespace) -> int:
    """``pdo dogfight-replay``: fly, then write the PNG and the ACMI file."""
    args.out.mkdir(parents=True, exist_ok=True)
    recording = fly(args.red, args.seed, args.max_steps)
    png = plot_trajectories(recording, args.out / f"dogfight-{args.red}-{args.seed}.png")
    acmi = to_acmi(recording, args.out / f"dogfight-{args.red}-{args.seed}.acmi")
    print(f"{len(recording.steps)} steps; blue locked red {sum(recording.blue_locks)}; wrote {png} and {acmi}")
    return 0


if __name__ == "__main__":  # the body of a `pdo` command: its parser, errors and aliases are the CLI's
    raise SystemExit("run `pdo dogfight-replay` (or python -m pdo.cli dogfight-replay): "
                     "this module is that command's body")
