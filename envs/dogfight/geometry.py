"""Air-combat geometry in a local north-east-down (NED) frame.

Body axes: x out of the nose, y out of the right wing, z down. Angles in radians.
* Antenna train angle (ATA) of A on T: angle between A's nose and the line of sight A -> T.
* Aspect angle (AA) of T seen from A: angle between T's nose and the line of sight A -> T, so
  0 when A sits on T's tail and pi when they meet head-on. (AA of T from A = pi - ATA of T on A.)

Plain ``math`` on 3-tuples: per env step this runs a few dozen times on 3-vectors, where numpy's
per-call overhead would cost more than the flight dynamics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

Vector = tuple[float, float, float]
#: WGS84 for the flat-earth arena around its origin.
_A, _E2 = 6378137.0, 6.69437999014e-3


@dataclass(slots=True, init=False)
class Kinematics:
    """What either aircraft reveals: position and velocity (NED, m and m/s), attitude, body rates.

    Treated as immutable. Not frozen, so that the altitude, the speed and (on first use) the
    rotation are computed once and then read as attributes: an env step reads each aircraft's
    rotation three to four times (nose, line of sight, relative velocity, the expert), and a
    frozen dataclass costs a microsecond more to build (issue 30)."""

    position: Vector
    velocity: Vector
    roll: float
    pitch: float
    heading: float
    body_rates: Vector  # p, q, r (rad/s)
    altitude: float  # -position[2]
    speed: float  # |velocity|
    _rotation: tuple[Vector, Vector, Vector] | None = field(repr=False, compare=False)
    _sincos: tuple[float, float, float, float, float, float] | None = field(repr=False, compare=False)

    def __init__(self, position: Vector, velocity: Vector, roll: float, pitch: float, heading: float,
                 body_rates: Vector) -> None:
        self.position, self.velocity, self.body_rates = position, velocity, body_rates
        self.roll, self.pitch, self.heading = roll, pitch, heading
        self.altitude = -position[2]
        v0, v1, v2 = velocity
        self.speed = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        self._rotation = self._sincos = None

    def body_to_ned(self) -> tuple[Vector, Vector, Vector]:
        """Rows of ``R`` with ``v_ned = R v_body`` (aerospace z-y-x rotation sequence)."""
        rotation = self._rotation
        if rotation is None:
            sr, cr, sp, cp, sh, ch = self.sincos()
            rotation = self._rotation = (
                (cp * ch, sr * sp * ch - cr * sh, cr * sp * ch + sr * sh),
                (cp * sh, sr * sp * sh + cr * ch, cr * sp * sh - sr * ch),
                (-sp, sr * cp, cr * cp),
            )
        return rotation

    def sincos(self) -> tuple[float, float, float, float, float, float]:
        """sin and cos of roll, pitch and heading, in that order (cached)."""
        values = self._sincos
        if values is None:
            roll, pitch, heading = self.roll, self.pitch, self.heading
            values = self._sincos = (math.sin(roll), math.cos(roll), math.sin(pitch), math.cos(pitch),
                                     math.sin(heading), math.cos(heading))
        return values

    def nose(self) -> Vector:
        """The body x axis in NED: the rotation's first column."""
        r = self.body_to_ned()
        return (r[0][0], r[1][0], r[2][0])

    def to_body(self, v: Vector) -> Vector:
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = self.body_to_ned()
        v0, v1, v2 = v
        return (r00 * v0 + r10 * v1 + r20 * v2, r01 * v0 + r11 * v1 + r21 * v2, r02 * v0 + r12 * v1 + r22 * v2)


def _angle(a: Vector, b: Vector) -> float:
    (a0, a1, a2), (b0, b1, b2) = a, b  # the dot products written out: twice an env step
    norm = math.sqrt((a0 * a0 + a1 * a1 + a2 * a2) * (b0 * b0 + b1 * b1 + b2 * b2))
    return 0.0 if norm == 0.0 else math.acos(max(-1.0, min(1.0, (a0 * b0 + a1 * b1 + a2 * b2) / norm)))


@dataclass(slots=True)
class Engagement:
    """Everything an observation, a lock check, a reward or the expert needs, computed once."""

    own: Kinematics
    other: Kinematics
    los: Vector  # NED, own -> other
    range_m: float
    ata: float  # own on other
    threat_ata: float  # other on own
    closing_mps: float  # positive while the range shrinks
    #: aspect angle of the other aircraft seen from own (0: own on its tail): pi - threat_ata
    aspect: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.aspect = math.pi - self.threat_ata

    @classmethod
    def of(cls, own: Kinematics, other: Kinematics) -> Engagement:
        # the differences and dot products written out: this runs every env step
        (px, py, pz), (qx, qy, qz) = other.position, own.position
        los = (px - qx, py - qy, pz - qz)
        rng = math.sqrt(los[0] * los[0] + los[1] * los[1] + los[2] * los[2])
        (ux, uy, uz), (wx, wy, wz) = other.velocity, own.velocity
        closing = 0.0 if rng == 0.0 else -((ux - wx) * los[0] + (uy - wy) * los[1] + (uz - wz) * los[2]) / rng
        back = (-los[0], -los[1], -los[2])
        return cls(own, other, los, rng, _angle(own.nose(), los), _angle(other.nose(), back), closing)

    def flipped(self) -> Engagement:
        return Engagement(self.other, self.own, (-self.los[0], -self.los[1], -self.los[2]), self.range_m,
                          self.threat_ata, self.ata, self.closing_mps)

    def own_locks(self, cone_rad: float, max_range_m: float) -> bool:
        """The paper's lock: the other inside own nose cone and within range."""
        return self.range_m <= max_range_m and self.ata <= cone_rad

    def other_locks(self, cone_rad: float, max_range_m: float) -> bool:
        return self.range_m <= max_range_m and self.threat_ata <= cone_rad


def antenna_train_angle(attacker: Kinematics, target: Kinematics) -> float:
    return Engagement.of(attacker, target).ata


def aspect_angle(attacker: Kinematics, target: Kinematics) -> float:
    return Engagement.of(attacker, target).aspect


def distance(a: Kinematics, b: Kinematics) -> float:
    return Engagement.of(a, b).range_m


def locks(attacker: Kinematics, target: Kinematics, cone_rad: float, max_range_m: float) -> bool:
    return Engagement.of(attacker, target).own_locks(cone_rad, max_range_m)


@lru_cache(maxsize=8)
def _radii(lat0_deg: float) -> tuple[float, float]:
    """Meridian and east-west (prime vertical times cos lat) radii of curvature at the origin."""
    lat0 = math.radians(lat0_deg)
    sin2 = math.sin(lat0) ** 2
    meridian = _A * (1 - _E2) / (1 - _E2 * sin2) ** 1.5
    return meridian, _A / math.sqrt(1 - _E2 * sin2) * math.cos(lat0)


def geodetic_to_ned(lat_deg: float, lon_deg: float, alt_m: float, origin: tuple[float, float]) -> Vector:
    """Flat-earth NED position relative to the arena origin (error < 1 m over tens of km)."""
    meridian, parallel = _radii(origin[0])
    return (math.radians(lat_deg - origin[0]) * meridian, math.radians(lon_deg - origin[1]) * parallel, -alt_m)


def ned_to_geodetic(north: float, east: float, origin: tuple[float, float]) -> tuple[float, float]:
    """Inverse of :func:`geodetic_to_ned` for the horizontal position (geodetic degrees)."""
    meridian, parallel = _radii(origin[0])
    return origin[0] + math.degrees(north / meridian), origin[1] + math.degrees(east / parallel)
