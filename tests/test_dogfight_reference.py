"""The dogfight env computes, bit for bit, what it computed when tests/data/dogfight_reference.npz
was recorded: observations, rewards, ends and infos of three seeded pairs of episodes (random red
against the expert, a turning red against the expert, random red against a self-play blue)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "data"))
import dogfight_reference

RECORDED = np.load(dogfight_reference.FILE)


@pytest.mark.parametrize("name", sorted(dogfight_reference.episodes()))
def test_the_env_replays_its_recorded_episodes_bit_for_bit(name):
    played = dogfight_reference.play(name)
    recorded = {key.split("/", 1)[1]: RECORDED[key] for key in RECORDED.files if key.startswith(f"{name}/")}
    assert set(played) == set(recorded)
    for key, value in played.items():
        # array_equal, not allclose: the same floats, and the same number of steps
        assert value.shape == recorded[key].shape and np.array_equal(value, recorded[key]), key
    assert len(played["rewards"]) > 100  # real episodes, not an immediate exit
