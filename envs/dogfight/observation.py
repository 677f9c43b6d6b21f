"""The ego-relative observation, the same function for either pilot (so blue sees what red sees)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import Engagement, Kinematics

SPEED_SCALE = 340.0  # m/s, about Mach 1 at altitude
RANGE_SCALE = 10_000.0  # m

#: names of the observation components, in order (documented in DogfightEnv's docstring).
OBSERVATION_NAMES = (
    "own_height_above_floor", "own_north", "own_east", "own_speed",
    "own_sin_roll", "own_cos_roll", "own_sin_pitch", "own_cos_pitch", "own_sin_heading", "own_cos_heading",
    "own_roll_rate", "own_pitch_rate", "own_yaw_rate", "own_climb_rate",
    "los_body_x", "los_body_y", "los_body_z",
    "rel_velocity_body_x", "rel_velocity_body_y", "rel_velocity_body_z",
    "range", "cos_ata", "sin_ata", "cos_aa", "sin_aa", "cos_threat_ata", "sin_threat_ata",
    "other_height_above_floor", "other_speed", "other_sin_roll", "other_cos_roll", "other_sin_pitch",
    "other_cos_pitch", "sin_rel_heading", "cos_rel_heading",
    "own_lock_count", "other_lock_count", "time",
)
#: with ``los_direction``: the line of sight as a unit vector in own body axes, appended. In the range-scaled
#: ``los_body_*`` a target 10 degrees right at the 1 km lock range is 0.017 (left or right shows nowhere else:
#: the ATA's sine is unsigned); here it is 0.17 at any range (issue 24)
LOS_DIRECTION_NAMES = ("los_dir_body_x", "los_dir_body_y", "los_dir_body_z")


def observation_names(los_direction: bool = False) -> tuple[str, ...]:
    return OBSERVATION_NAMES + (LOS_DIRECTION_NAMES if los_direction else ())


@dataclass(frozen=True)
class Arena:
    floor_m: float
    ceiling_m: float
    half_width_m: float

    def height(self, k: Kinematics) -> float:
        return (k.altitude - self.floor_m) / (self.ceiling_m - self.floor_m)

    def contains(self, k: Kinematics) -> bool:
        north, east, _ = k.position
        return (self.floor_m <= k.altitude <= self.ceiling_m and abs(north) <= self.half_width_m
                and abs(east) <= self.half_width_m)


def observe(
    e: Engagement, own_locks: int, other_locks: int, step: int, arena: Arena, lock_limit: int, max_steps: int,
    los_direction: bool = False,
) -> np.ndarray:
    """38 floats (41 with ``los_direction``), each roughly in [-1, 1] in normal flight (see
    :func:`observation_names`), from own's side."""
    own, other = e.own, e.other
    los = own.to_body(e.los)
    relative = (other.velocity[0] - own.velocity[0], other.velocity[1] - own.velocity[1],
                other.velocity[2] - own.velocity[2])
    rel_velocity = own.to_body(relative)
    rel_heading = other.heading - own.heading
    p, q, r = own.body_rates
    sin_roll, cos_roll, sin_pitch, cos_pitch, sin_heading, cos_heading = own.sincos()
    other_sin_roll, other_cos_roll, other_sin_pitch, other_cos_pitch, _, _ = other.sincos()
    ata, threat_ata = e.ata, e.threat_ata
    aspect = math.pi - threat_ata
    return np.array([
        arena.height(own), own.position[0] / arena.half_width_m, own.position[1] / arena.half_width_m,
        own.speed / SPEED_SCALE,
        sin_roll, cos_roll, sin_pitch, cos_pitch, sin_heading, cos_heading,
        p / math.pi, q / math.pi, r / math.pi, -own.velocity[2] / SPEED_SCALE,
        los[0] / RANGE_SCALE, los[1] / RANGE_SCALE, los[2] / RANGE_SCALE,
        rel_velocity[0] / SPEED_SCALE, rel_velocity[1] / SPEED_SCALE, rel_velocity[2] / SPEED_SCALE,
        e.range_m / RANGE_SCALE,
        math.cos(ata), math.sin(ata), math.cos(aspect), math.sin(aspect),
        math.cos(threat_ata), math.sin(threat_ata),
        arena.height(other), other.speed / SPEED_SCALE,
        other_sin_roll, other_cos_roll, other_sin_pitch, other_cos_pitch,
        math.sin(rel_heading), math.cos(rel_heading),
        own_locks / lock_limit, other_locks / lock_limit, step / max_steps,
        *((los[0] / max(e.range_m, 1.0), los[1] / max(e.range_m, 1.0), los[2] / max(e.range_m, 1.0))
          if los_direction else ()),
    ], dtype=np.float32)
