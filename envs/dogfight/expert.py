"""The scripted blue pilot: bank-to-turn pursuit in the spirit of the paper's expert.

The paper's expert "controls the elevator and rudder in order to minimize the antenna train
angle and the distance from the red agent. It decelerates and applies brakes when the aspect
angle is below 30 degrees and the distance is less than 3 km. The above action takes a
definite value of 0.9, and the remaining values are uniformly sampled from [-0.1, 0.1]."
Taken literally this does not fly a JSBSim F-16 (rudder barely turns it; it crashes or parks
behind its target), so, as documented in docs/dogfight.md:

* it turns by banking and pulling: roll the lift vector onto the line of sight (aileron), pull
  in proportion to the line of sight's elevation above the nose (elevator), and use the rudder
  only for small azimuth errors near the nose;
* "the definite value of 0.9" is the saturation of every command it decides; a volume the
  current rule leaves undecided (the rudder away from the nose) is drawn from U[-0.1, 0.1];
* throttle: afterburner (0.9) by default; idle and speedbrake (-0.9) while on red's tail
  (aspect < 30 deg), inside 3 km and closing faster than a closure that shrinks with the range
  (``(range - standoff_m) / closure_time_s``), so that it settles behind red instead of
  overshooting;
* a low-altitude guard (and a ceiling guard, also where the climb would reach the ceiling
  within ``ceiling_lookahead_s``) levels the wings and pulls up (or pushes over);
* a wall guard (given the arena's half-width): heading out of the box within ``wall_guard_m`` of
  a side, it breaks off and turns back towards the centre at ``wall_bank_deg`` of bank. The
  paper's expert says nothing of the arena; without this, a red ahead of blue leads it out of the
  box, which ends the episode at no cost to red (docs/dogfight.md).

``ExpertParams(rule="literal")`` flies the paper's sentence as written instead (``literal_action``):
elevator and rudder at +-0.9 towards the line of sight, -0.9 (idle and speedbrake) under the
braking condition, every other volume from U[-0.1, 0.1], no guards. It is a much weaker pilot
(docs/dogfight.md measures both), and the only reading of the paper's expert with no parts of ours.

Pure: it sees only the two aircraft's kinematics (what red's observation holds) and its own rng.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import Engagement


@dataclass(frozen=True)
class ExpertParams:
    rule: str = "bank_to_turn"  # or "literal": the paper's sentence as written (literal_action)
    command: float = 0.9  # the paper's "definite value"
    noise: float = 0.1  # undecided volumes ~ U[-noise, noise]
    roll_gain: float = 1.2  # aileron per rad of bank error
    roll_damping: float = 0.25  # aileron per rad/s of roll rate
    pitch_gain: float = 2.5  # elevator per rad of line-of-sight elevation above the nose
    yaw_gain: float = 3.0  # rudder per rad of azimuth error (near the nose only)
    rudder_cone_deg: float = 8.0
    level_cone_deg: float = 3.0  # inside it, hold the wings rather than chase the bank error
    brake_aspect_deg: float = 30.0
    brake_range_m: float = 3000.0
    standoff_m: float = 450.0  # the range it slows down towards while on red's tail
    closure_time_s: float = 8.0
    floor_guard_m: float = 1200.0  # start recovering this far above the floor
    ceiling_guard_m: float = 800.0
    max_dive_deg: float = 35.0  # below the floor guard's double, never dive steeper
    ceiling_lookahead_s: float = 8.0  # guard too where the climb reaches the guard within this time
    wall_guard_m: float = 7000.0  # turn back this far inside a side while heading out (0: no wall guard) ...
    wall_radii: float = 2.0  # ... or this many level-turn radii at the turn's bank, if farther (fast and high)
    wall_bank_deg: float = 70.0  # the bank of the turn back (a 7 g limit F-16 at 250-350 m/s: 2-4 km radius)
    wall_ceiling_bank_deg: float = 85.0  # the bank of a turn back under the ceiling: the pull turns, not climbs
    literal_guards: bool = False  # the literal rule with the floor and ceiling guards

    def __post_init__(self) -> None:
        if self.rule not in ("bank_to_turn", "literal"):
            raise ValueError(f"expert rule must be 'bank_to_turn' or 'literal', not {self.rule!r}")
        if not 0.0 < self.command <= 1.0:  # the env applies the commands unclipped
            raise ValueError(f"expert command must lie in (0, 1], got {self.command!r}")
        # the angles every step needs, converted once (not fields: eq, repr and replace ignore them)
        for name, value in (("level_cone", math.radians(self.level_cone_deg)),
                            ("rudder_cone", math.radians(self.rudder_cone_deg)),
                            ("brake_aspect", math.radians(self.brake_aspect_deg)),
                            ("wall_bank_tan", math.tan(math.radians(self.wall_bank_deg)))):
            object.__setattr__(self, f"_{name}", value)


class UniformDraws:
    """The expert's noise: the values ``np.random.Generator.uniform`` would give, drawn in blocks.

    ``Generator.uniform(low, high)`` is ``low + (high - low) * u`` with ``u`` the generator's next
    double, so a block of ``random()`` yields the same numbers in the same order, at a tenth of a
    scalar call's 2-4 us (issue 30; ``tests/test_dogfight.py`` checks them equal)."""

    __slots__ = ("_block", "_next", "_rng", "_size")

    def __init__(self, rng: np.random.Generator, block: int = 256) -> None:
        self._rng, self._size = rng, block
        self._block: list[float] = []
        self._next = 0

    def uniform(self, low: float = 0.0, high: float = 1.0) -> float:
        if self._next == len(self._block):
            self._block, self._next = self._rng.random(self._size).tolist(), 0
        u = self._block[self._next]
        self._next += 1
        return low + (high - low) * u


def expert_action(*args, **kwargs) -> np.ndarray:
    """:func:`expert_commands` as an array (the benches' and scripted pilots' form)."""
    return np.array(expert_commands(*args, **kwargs))


def expert_commands(
    e: Engagement,
    rng: np.random.Generator,
    floor_m: float,
    ceiling_m: float,
    params: ExpertParams = ExpertParams(),
    half_width_m: float | None = None,
) -> tuple[float, float, float, float]:
    """The 4 commands (brake-and-throttle, elevator, roll, rudder) for ``e.own`` chasing ``e.other``,
    as floats: the env's path, which needs no array (issue 30).

    ``half_width_m``: the arena's square half-width, for the wall guard (None: no wall guard)."""
    if params.rule == "literal":
        return literal_commands(e, rng, floor_m, ceiling_m, params, half_width_m)
    own, c = e.own, params.command
    x, y, z = own.to_body(e.los)
    off_boresight = math.atan2(math.hypot(y, z), x)
    # bank error: the roll that puts the line of sight in the plane of symmetry above the nose
    bank_error = math.atan2(y, -z) if off_boresight > params._level_cone else -own.roll * 0.5
    aileron = params.roll_gain * bank_error - params.roll_damping * own.body_rates[0]
    elevation = math.atan2(-z, math.hypot(x, y)) if x > 0 else math.pi / 2  # behind: pull hard
    elevator = -params.pitch_gain * elevation * max(0.0, math.cos(bank_error))
    if off_boresight < params._rudder_cone:
        rudder = params.yaw_gain * math.atan2(y, x)
    else:
        rudder = rng.uniform(-params.noise, params.noise)

    throttle = c
    if _braking(e, params):
        wanted_closure = (e.range_m - params.standoff_m) / params.closure_time_s
        if e.closing_mps > wanted_closure:
            throttle = -c

    throttle, elevator, aileron = _guarded(own, (throttle, elevator, aileron), floor_m, ceiling_m, params,
                                           half_width_m)
    return (min(c, max(-c, throttle)), min(c, max(-c, elevator)), min(c, max(-c, aileron)), min(c, max(-c, rudder)))


def _guarded(own, commands: tuple[float, float, float], floor_m: float, ceiling_m: float,
             params: ExpertParams, half_width_m: float | None = None) -> tuple[float, float, float]:
    """Throttle, elevator and aileron, overridden near the floor (wings level, pull, full power),
    the ceiling (push over) or, heading out, a side of the box (turn back to the centre). The
    floor comes first: a turn back at the floor would bank into it."""
    throttle, elevator, aileron = commands
    c = params.command
    turning_back = half_width_m is not None and params.wall_guard_m > 0 and _heading_out(own, half_width_m, params)
    altitude = own.altitude
    climb = max(0.0, -own.velocity[2])
    near_ceiling = altitude + climb * params.ceiling_lookahead_s > ceiling_m - params.ceiling_guard_m
    climbing_out = near_ceiling and climb > 0.0
    if turning_back and not climbing_out:
        elevator, aileron = _turn_to_centre(own, params, params.wall_ceiling_bank_deg if near_ceiling
                                            else params.wall_bank_deg)
    if altitude < floor_m + params.floor_guard_m or (
        altitude < floor_m + 2 * params.floor_guard_m and _climb_angle(own) < -math.radians(params.max_dive_deg)
    ):
        aileron = -params.roll_gain * own.roll - params.roll_damping * own.body_rates[0]
        elevator = -c if abs(own.roll) < math.radians(60) else 0.0
        throttle = c
    elif climbing_out or (near_ceiling and not turning_back):
        # wings level, then push over (at a steep bank a push only turns it); climbing towards the
        # ceiling this comes before the turn back, which resumes level under the ceiling at 85 degrees
        aileron = -params.roll_gain * own.roll - params.roll_damping * own.body_rates[0]
        elevator = 0.5 * c if abs(own.roll) < math.radians(60) else 0.0
    return throttle, elevator, aileron


def _climb_angle(own) -> float:
    return -math.asin(max(-1.0, min(1.0, own.velocity[2] / max(own.speed, 1.0))))


def _heading_out(own, half_width_m: float, params: ExpertParams) -> bool:
    """Within the wall guard of a side and flying towards it: ``wall_guard_m``, or ``wall_radii``
    level-turn radii at ``wall_bank_deg`` if farther (2 radii: 3.6 km at 250 m/s, 8.6 km at 350)."""
    north, east, _ = own.position
    v_north, v_east, _ = own.velocity
    radius = (v_north * v_north + v_east * v_east) / (9.81 * params._wall_bank_tan)
    guard = max(params.wall_guard_m, params.wall_radii * radius)
    return ((abs(north) > half_width_m - guard and north * v_north > 0)
            or (abs(east) > half_width_m - guard and east * v_east > 0))


def _turn_to_centre(own, params: ExpertParams, bank_deg: float) -> tuple[float, float]:
    """Elevator and aileron of a turn at ``bank_deg`` towards the arena's centre, on the side it lies."""
    north, east, _ = own.position
    x, y, _ = own.to_body((-north, -east, 0.0))
    # the centre near dead astern: keep turning the way it banks, or the side flips every step
    side = own.roll if abs(y) < 0.2 * math.hypot(x, y) and x < 0 else y
    bank = math.copysign(math.radians(bank_deg), side)
    aileron = params.roll_gain * (bank - own.roll) - params.roll_damping * own.body_rates[0]
    # pull once the bank is set, so the lift turns it rather than climbs it
    elevator = -params.command if abs(bank - own.roll) < math.radians(20) else 0.0
    return elevator, aileron


def _braking(e: Engagement, params: ExpertParams) -> bool:
    return e.aspect < params._brake_aspect and e.range_m < params.brake_range_m


def literal_action(e: Engagement, rng: np.random.Generator, floor_m: float, ceiling_m: float,
                   params: ExpertParams = ExpertParams(), half_width_m: float | None = None) -> np.ndarray:
    return np.array(literal_commands(e, rng, floor_m, ceiling_m, params, half_width_m))


def literal_commands(e: Engagement, rng: np.random.Generator, floor_m: float, ceiling_m: float,
                     params: ExpertParams = ExpertParams(),
                     half_width_m: float | None = None) -> tuple[float, float, float, float]:
    """The paper's expert word for word: elevator and rudder at the definite value 0.9, each
    towards the line of sight (shrinking the antenna train angle); decelerate and brake (-0.9)
    when the aspect angle is below 30 degrees inside 3 km; the remaining volumes (throttle
    otherwise, and roll) from U[-0.1, 0.1]. With ``params.literal_guards`` the floor and
    ceiling guards (and, given ``half_width_m``, the wall guard) of the bank-to-turn rule keep it in
    the arena."""
    c, noise = params.command, params.noise
    _, y, z = e.own.to_body(e.los)
    elevator = -c if z < 0 else c  # line of sight above the nose (body z down): pull
    rudder = c if y > 0 else -c  # to the right: right rudder
    throttle = -c if _braking(e, params) else rng.uniform(-noise, noise)
    aileron = rng.uniform(-noise, noise)
    if params.literal_guards:
        throttle, elevator, aileron = _guarded(e.own, (throttle, elevator, aileron), floor_m, ceiling_m, params,
                                               half_width_m)
    return (min(c, max(-c, throttle)), min(c, max(-c, elevator)), min(c, max(-c, aileron)), min(c, max(-c, rudder)))
