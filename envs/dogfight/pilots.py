"""Scripted red pilots for tests and the expert's validation: level, turning, random."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .geometry import Kinematics

RedPilot = Callable[[Kinematics, np.random.Generator], np.ndarray]


def attitude_hold(bank_deg: float, hold_alt_m: float, extra_pull: float = 0.0) -> RedPilot:
    """Military power, a constant bank (0: straight and level) and an altitude hold through pitch."""
    bank = math.radians(bank_deg)

    def pilot(k: Kinematics, rng: np.random.Generator) -> np.ndarray:
        pitch_wanted = max(-0.2, min(0.2, 0.0005 * (hold_alt_m - k.altitude))) + 0.03
        elevator = -3.0 * (pitch_wanted - k.pitch) - extra_pull
        aileron = 1.2 * (bank - k.roll) - 0.25 * k.body_rates[0]
        return np.clip(np.array([0.0, elevator, aileron, 0.0]), -1.0, 1.0)

    return pilot


def straight_and_level(hold_alt_m: float) -> RedPilot:
    return attitude_hold(0.0, hold_alt_m)


def constant_bank_turn(hold_alt_m: float, bank_deg: float = 45.0) -> RedPilot:
    # pull a little more in the bank so the turn holds its altitude
    return attitude_hold(bank_deg, hold_alt_m, extra_pull=0.3)


def uniform_random(k: Kinematics, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(-1.0, 1.0, 4)
