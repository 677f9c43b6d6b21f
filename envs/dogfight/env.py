"""``pdo/Dogfight-v0``: the paper's 2-agent dogfight on two JSBSim F-16s."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from .aircraft import Aircraft, InitialCondition, clip_volumes
from .expert import ExpertParams, UniformDraws, expert_commands
from .geometry import Engagement, Kinematics
from .observation import Arena, observation_names, observe
from .recording import EpisodeRecording

Opponent = Callable[[np.ndarray], np.ndarray]


class DogfightEnv(gym.Env):
    """Two F-16s (JSBSim) in a bounded arena; the agent pilots red, a scripted expert flies blue.

    ## Description
    The paper's "2-Agent Dogfight Environment": red must lock blue (blue inside red's nose
    cone and within range) while evading blue's lock. Blue is the scripted expert of
    ``expert.py`` (bank-to-turn pursuit; see docs/dogfight.md) or any callable opponent
    (self-play). Physics at ``sim_hz`` (60 Hz); the pilots decide every ``decimation`` (6)
    physics steps, i.e. at 10 Hz.

    ## Action space
    ``Box(-1, 1, (4,))``: 0 brake-and-throttle (throttle ``(a + 1) / 2``: 0 military power,
    above afterburner; below -0.5 the speedbrake deploys), 1 elevator (negative pulls the nose
    up), 2 roll (aileron; a roll-rate command), 3 rudder.

    ## Observation space
    ``Box(-inf, inf, (38,))``, ego-relative to red (blue's observation is the same function
    with the roles swapped). Lengths are divided by 10 km, speeds by 340 m/s, rates by pi.

    | idx | component |
    | --- | --- |
    | 0 | own height above the floor / (ceiling - floor) |
    | 1-2 | own north, east / arena half-width |
    | 3 | own true airspeed |
    | 4-9 | sin, cos of own roll, pitch, heading |
    | 10-12 | own body rates p, q, r |
    | 13 | own climb rate |
    | 14-16 | line of sight to the other aircraft in own body axes (x nose, y right wing, z down) |
    | 17-19 | other's velocity minus own, in own body axes |
    | 20 | range |
    | 21-22 | cos, sin of own antenna train angle (ATA) on the other |
    | 23-24 | cos, sin of the other's aspect angle (0: own aircraft on its tail) |
    | 25-26 | cos, sin of the other's ATA on own aircraft (the threat) |
    | 27-28 | other's height above the floor, airspeed |
    | 29-32 | sin, cos of the other's roll and pitch |
    | 33-34 | sin, cos of the other's heading minus own |
    | 35-36 | lock counters (own on other, other on own) / lock_limit |
    | 37 | step / max_steps |

    ## Rewards
    Evaluation reward (``reward_mode="eval"``, the paper's): +``lock_reward`` per step while red
    locks blue, -``lock_reward`` while blue locks red (both in one step: 0),
    ``out_of_bounds_penalty`` (-1000) once when red leaves the arena (blue leaving ends the
    episode without a penalty). The lowest possible episode return (cumulative counting) is
    ``-lock_reward * min(lock_limit + 1, max_steps) + out_of_bounds_penalty`` (-2001; see
    docs/dogfight.md).
    ``reward_mode="shaped"`` adds potential-based shaping
    ``gamma * Phi(s') - Phi(s)`` (``Phi(terminal) = 0``), which leaves the optimal policy
    unchanged: ``Phi = w_track (1 - ATA_red / pi) + w_tail (1 - AA_blue / pi)
    - w_threat (1 - ATA_blue / pi) + w_range exp(-max(0, range - lock_range) / range_scale)
    - w_floor max(0, 1 - (altitude_red - floor) / floor_margin) - w_stall max(0, 1 - speed_red / stall_margin)``
    (the last two, 0 by default, make red's energy visible before it sinks into the floor).
    Shaped mode also adds the dense per-step terms of ``_dense`` (``w_attack``, ``w_defend``,
    ``w_boundary``, 0 by default): attack pays for pointing at blue near it, safety (``1 -
    defend``) for not being pointed at, and the boundary charges for nearing a side of the arena.
    They pay every step, so they change what is optimal, and they exist for training only (in
    ``info["reward_dense"]``, part of ``reward_shaping``).
    ``info["reward_eval"] + info["reward_shaping"] == reward`` always.

    ## Starting state
    Without options: red at the arena centre at an altitude drawn from ``start_alt_m``, blue at
    a range drawn from ``start_range_m`` on a uniform bearing, altitude offset within
    ``start_alt_spread_m``, both headings uniform in [0, 360), speeds from ``start_speed_mps``.
    With ``offensive_start_share`` > 0 that share of the starts puts red behind blue instead
    (``_offensive_start``; for training: evaluation keeps the share at 0, and at 0 the starts
    take exactly the draws they always did).
    ``reset(options={"red": {...}, "blue": {...}})`` places either explicitly with
    ``north_m, east_m, alt_m, heading_deg, speed_mps``.

    ## Episode end
    Truncated after ``max_steps`` (3000) steps; terminated when an aircraft leaves the arena
    (floor, ceiling, square of half-width ``half_width_m``) or has been locked for more than
    ``lock_limit`` (1000) steps (cumulative, or consecutive with ``lock_counting="consecutive"``).

    ## Info
    Every step: ``eval_reward``, ``reward_eval``, ``reward_shaping``, ``red_locks_blue``,
    ``blue_locks_red``, ``red_lock_count``, ``blue_lock_count``, ``range_m``, ``ata_deg``,
    ``aa_deg``. At episode end also ``descriptor`` (mean elevator and mean roll commanded by red,
    each in [-1, 1]) and ``termination`` (``time_limit``, ``red_out_of_bounds``,
    ``blue_out_of_bounds``, ``red_locked_out``, ``blue_locked_out``).

    ## Arguments
    Every number above is a constructor argument: ``decimation``, ``sim_hz``, ``max_steps``,
    ``lock_cone_deg``, ``lock_range_m``, ``lock_limit``, ``lock_counting``, ``floor_m``,
    ``ceiling_m``, ``half_width_m``, the start ranges, ``reward_mode``, ``lock_reward``,
    ``out_of_bounds_penalty``, the shaping weights ``w_*``, ``range_scale_m``, ``floor_margin_m``,
    ``stall_margin_mps``, ``dense_ata_scale_deg``, ``boundary_margin_m``, ``offensive_start_share``,
    ``los_direction`` (append the line of sight as a unit vector in body axes, 41 floats: the range-scaled
    one is 0.017 for a target 10 degrees off the nose at lock range) and
    ``shaping_gamma``, ``opponent`` (a callable from blue's observation to blue's action, for
    self-play; default the expert), ``expert`` (its ExpertParams), ``origin`` (geodetic
    latitude and longitude of the arena centre), ``fuel_fraction`` (of the F-16's internal
    tanks at the start; the model's own 43% lasts about 4 minutes at afterburner, less than an
    episode) and ``record`` (keep an EpisodeRecording for plots and Tacview export).

    ## Version history
    v0: initial version. Changed within v0: red's out-of-bounds penalty is for its own exit only
    (it was also given when blue left the arena); blue's exit still ends the episode. The expert
    got a wall guard (it turns back before leaving the box); the dense terms and offensive starts
    were added, off by default.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": [], "render_fps": 10}

    def __init__(
        self,
        decimation: int = 6,
        sim_hz: float = 60.0,
        max_steps: int = 3000,
        lock_cone_deg: float = 10.0,
        lock_range_m: float = 1000.0,
        lock_limit: int = 1000,
        lock_counting: str = "cumulative",
        floor_m: float = 1000.0,
        ceiling_m: float = 12000.0,
        half_width_m: float = 20000.0,
        start_alt_m: tuple[float, float] = (4000.0, 8000.0),
        start_alt_spread_m: float = 500.0,
        start_range_m: tuple[float, float] = (2000.0, 6000.0),
        start_speed_mps: tuple[float, float] = (220.0, 280.0),
        reward_mode: str = "shaped",
        lock_reward: float = 1.0,
        out_of_bounds_penalty: float = -1000.0,
        shaping_gamma: float = 0.999,
        w_track: float = 1.0,
        w_tail: float = 1.0,
        w_threat: float = 1.0,
        w_range: float = 1.0,
        range_scale_m: float = 3000.0,
        w_floor: float = 0.0,
        floor_margin_m: float = 2000.0,
        w_stall: float = 0.0,
        stall_margin_mps: float = 120.0,
        w_attack: float = 0.0,
        w_defend: float = 0.0,
        dense_ata_scale_deg: float = 30.0,
        w_boundary: float = 0.0,
        boundary_margin_m: float = 1500.0,
        offensive_start_share: float = 0.0,
        los_direction: bool = False,
        opponent: Opponent | None = None,
        expert: ExpertParams | dict | None = None,
        origin: tuple[float, float] = (0.0, 0.0),
        fuel_fraction: float = 1.0,
        record: bool = False,
    ) -> None:
        if reward_mode not in ("shaped", "eval"):
            raise ValueError(f"reward_mode must be 'shaped' or 'eval', got {reward_mode!r}")
        if lock_counting not in ("cumulative", "consecutive"):
            raise ValueError(f"lock_counting must be 'cumulative' or 'consecutive', got {lock_counting!r}")
        if decimation < 1 or max_steps < 1 or lock_limit < 1:
            raise ValueError("decimation, max_steps and lock_limit must be >= 1")
        if not floor_m < ceiling_m:
            raise ValueError("floor_m must lie below ceiling_m")
        if not 0.0 <= offensive_start_share <= 1.0:
            raise ValueError(f"offensive_start_share must lie in [0, 1], got {offensive_start_share!r}")
        if dense_ata_scale_deg <= 0 or boundary_margin_m <= 0:
            raise ValueError("dense_ata_scale_deg and boundary_margin_m must be > 0")
        self.decimation, self.sim_hz, self.max_steps = decimation, sim_hz, max_steps
        self.lock_cone = math.radians(lock_cone_deg)
        self.lock_range_m, self.lock_limit, self.lock_counting = lock_range_m, lock_limit, lock_counting
        self.arena = Arena(floor_m, ceiling_m, half_width_m)
        self.start_alt_m, self.start_alt_spread_m = start_alt_m, start_alt_spread_m
        self.start_range_m, self.start_speed_mps = start_range_m, start_speed_mps
        self.reward_mode, self.lock_reward, self.out_of_bounds_penalty = reward_mode, lock_reward, out_of_bounds_penalty
        self.shaping_gamma = shaping_gamma
        self.weights = (w_track, w_tail, w_threat, w_range)
        self.range_scale_m = range_scale_m
        self.energy_weights = (w_floor, floor_margin_m, w_stall, stall_margin_mps)
        self.dense_weights = (w_attack, w_defend, w_boundary)
        self.dense_ata_scale = math.radians(dense_ata_scale_deg)
        self.boundary_margin_m = boundary_margin_m
        self.offensive_start_share = offensive_start_share
        # a dict from a config file, e.g. {rule: literal}
        self.opponent = opponent
        self.expert = expert if isinstance(expert, ExpertParams) else ExpertParams(**(expert or {}))
        self.origin, self.record, self.fuel_fraction = origin, record, fuel_fraction
        self.action_space = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.los_direction = los_direction
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (len(observation_names(los_direction)),), np.float32)
        self._red: Aircraft | None = None  # built on reset (a fresh env holds no JSBSim objects)
        self._blue: Aircraft | None = None
        self.recording: EpisodeRecording | None = None

    # ------------------------------------------------------------------ reset

    def _random_start(self) -> tuple[InitialCondition, InitialCondition]:
        rng = self.np_random
        # drawn only when offensive starts are on, so that the default (and evaluation) starts
        # take the same draws as before the option existed
        if self.offensive_start_share > 0 and rng.uniform() < self.offensive_start_share:
            return self._offensive_start()
        alt = rng.uniform(*self.start_alt_m)
        red = InitialCondition(0.0, 0.0, alt, rng.uniform(0, 360), rng.uniform(*self.start_speed_mps))
        rng_m, bearing = rng.uniform(*self.start_range_m), rng.uniform(0, 2 * math.pi)
        blue = InitialCondition(rng_m * math.cos(bearing), rng_m * math.sin(bearing),
                                alt + rng.uniform(-self.start_alt_spread_m, self.start_alt_spread_m),
                                rng.uniform(0, 360), rng.uniform(*self.start_speed_mps))
        return red, blue

    def _offensive_start(self) -> tuple[InitialCondition, InitialCondition]:
        """Red behind blue: blue at the start range ahead of red within 30 degrees of red's nose,
        flying away within 45 degrees of the line of sight (red starts near blue's tail)."""
        rng = self.np_random
        alt = rng.uniform(*self.start_alt_m)
        red_heading = rng.uniform(0, 360)
        bearing = math.radians(red_heading + rng.uniform(-30, 30))
        rng_m = rng.uniform(*self.start_range_m)
        red = InitialCondition(0.0, 0.0, alt, red_heading, rng.uniform(*self.start_speed_mps))
        blue = InitialCondition(rng_m * math.cos(bearing), rng_m * math.sin(bearing),
                                alt + rng.uniform(-self.start_alt_spread_m, self.start_alt_spread_m),
                                (math.degrees(bearing) + rng.uniform(-45, 45)) % 360,
                                rng.uniform(*self.start_speed_mps))
        return red, blue

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if options is not None and not isinstance(options, dict):
            raise ValueError("options must be a dict with optional 'red' and 'blue' initial conditions")
        options = options or {}
        unknown = set(options) - {"red", "blue"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; expected 'red' and/or 'blue'")
        red_ic, blue_ic = self._random_start()
        if "red" in options:
            red_ic = InitialCondition.from_options(options["red"], "red")
        if "blue" in options:
            blue_ic = InitialCondition.from_options(options["blue"], "blue")
        self._red = Aircraft(red_ic, self.origin, self.sim_hz, fuel_fraction=self.fuel_fraction)
        self._blue = Aircraft(blue_ic, self.origin, self.sim_hz, fuel_fraction=self.fuel_fraction)
        self._expert_rng = UniformDraws(np.random.default_rng(int(self.np_random.integers(2**63))))
        self._step = 0
        self._red_locks = self._blue_locks = 0  # counts: red locking blue, blue locking red
        self._action_sum = [0.0, 0.0, 0.0, 0.0]
        self._engagement = Engagement.of(self._red.kinematics(), self._blue.kinematics())
        self._potential = self._phi(self._engagement)
        self.recording = EpisodeRecording(self.origin, self.decimation / self.sim_hz) if self.record else None
        if self.recording is not None:
            self.recording.add(0, self._engagement.own, self._engagement.other, False, False)
        return self._observe(self._engagement), self._info(self._engagement, False, False, 0.0, 0.0)

    # ------------------------------------------------------------------ step

    def _observe(self, e: Engagement) -> np.ndarray:
        return observe(e, self._red_locks, self._blue_locks, self._step, self.arena, self.lock_limit, self.max_steps,
                       self.los_direction)

    def _fly_blue(self, e: Engagement) -> None:
        blue_view = e.flipped()
        if self.opponent is None:  # the expert's commands lie in [-command, command], inside [-1, 1]
            self._blue.apply_clipped(*expert_commands(blue_view, self._expert_rng, self.arena.floor_m,
                                                      self.arena.ceiling_m, self.expert, self.arena.half_width_m))
            return
        blue_obs = observe(blue_view, self._blue_locks, self._red_locks, self._step, self.arena, self.lock_limit,
                           self.max_steps, self.los_direction)
        self._blue.apply(np.asarray(self.opponent(blue_obs), np.float64))

    def _phi(self, e: Engagement) -> float:
        """Red's shaping potential: pointing at blue, sitting on its tail, out of its cone, in range."""
        w_track, w_tail, w_threat, w_range = self.weights
        excess = max(0.0, e.range_m - self.lock_range_m)
        w_floor, floor_margin, w_stall, stall_margin = self.energy_weights
        low = max(0.0, 1 - (e.own.altitude - self.arena.floor_m) / floor_margin)
        slow = max(0.0, 1 - e.own.speed / stall_margin)
        return (w_track * (1 - e.ata / math.pi) + w_tail * (1 - e.aspect / math.pi)
                - w_threat * (1 - e.threat_ata / math.pi) + w_range * math.exp(-excess / self.range_scale_m)
                - w_floor * low - w_stall * slow)

    def dense_terms(self, e: Engagement) -> tuple[float, float, float]:
        """Red's dense per-step terms before their weights: (attack, defend, boundary).

        ``attack = o(ATA_red) f(range)``, ``defend = o(ATA_blue) f(range)``, with
        ``o(ata) = exp(-ata / dense_ata_scale)`` (0.72 at the 10-degree lock cone for the default
        30 degrees) and ``f(range) = exp(-max(0, range - lock_range) / range_scale)`` (1 inside
        lock range); ``boundary`` rises from 0 to 1 over the last ``boundary_margin_m`` before
        red's nearest side of the arena (floor, ceiling or wall)."""
        reach = math.exp(-max(0.0, e.range_m - self.lock_range_m) / self.range_scale_m)
        north, east, _ = e.own.position
        arena = self.arena
        clearance = min(e.own.altitude - arena.floor_m, arena.ceiling_m - e.own.altitude,
                        arena.half_width_m - abs(north), arena.half_width_m - abs(east))
        return (math.exp(-e.ata / self.dense_ata_scale) * reach, math.exp(-e.threat_ata / self.dense_ata_scale) * reach,
                max(0.0, 1.0 - max(0.0, clearance) / self.boundary_margin_m))

    def _dense(self, e: Engagement) -> float:
        """The dense reward: ``w_attack attack + w_defend (1 - defend) - w_boundary boundary``.

        Not potential-based: it pays while the geometry lasts, so at ``w = 1`` a near-lock pays
        about what a lock does (docs/dogfight.md measures each term on scripted flights). Safety
        is paid as ``1 - defend`` rather than charged as ``-defend`` so that a step in the arena
        is worth at least 0 before the boundary term: charged, a red that blue points at earns
        more by leaving the arena early than by flying on (measured, docs/dogfight.md)."""
        attack, defend, boundary = self.dense_terms(e)
        w_attack, w_defend, w_boundary = self.dense_weights
        return w_attack * attack + w_defend * (1.0 - defend) - w_boundary * boundary

    def step(self, action):
        if self._red is None:
            raise RuntimeError("call reset() before step()")
        brake_throttle, elevator, aileron, rudder = _four_finite(action)
        self._red.apply_clipped(brake_throttle, elevator, aileron, rudder)
        self._fly_blue(self._engagement)
        # each FDM's physics steps in a row: the two never interact inside a decision, so the order is
        # free, and the second FDM's runs do not evict the first's working set between its steps
        red_run, blue_run = self._red.fdm.run, self._blue.fdm.run
        for _ in range(self.decimation):
            red_run()
        for _ in range(self.decimation):
            blue_run()
        self._step += 1
        self._action_sum[1] += elevator
        self._action_sum[2] += aileron
        e = self._engagement = Engagement.of(self._red.kinematics(), self._blue.kinematics())
        red, blue = e.own, e.other
        red_locks = e.own_locks(self.lock_cone, self.lock_range_m)
        blue_locks = e.other_locks(self.lock_cone, self.lock_range_m)
        if self.lock_counting == "consecutive":
            self._red_locks = self._red_locks + 1 if red_locks else 0
            self._blue_locks = self._blue_locks + 1 if blue_locks else 0
        else:
            self._red_locks += red_locks
            self._blue_locks += blue_locks

        eval_reward = self.lock_reward * (float(red_locks) - float(blue_locks))
        cause = None
        if not self.arena.contains(red):
            cause = "red_out_of_bounds"
        elif not self.arena.contains(blue):
            cause = "blue_out_of_bounds"
        elif self._blue_locks > self.lock_limit:
            cause = "red_locked_out"
        elif self._red_locks > self.lock_limit:
            cause = "blue_locked_out"
        if cause == "red_out_of_bounds":  # only red's own exit (the paper); blue's just ends the episode
            eval_reward += self.out_of_bounds_penalty
        terminated = cause is not None
        truncated = not terminated and self._step >= self.max_steps
        if truncated:
            cause = "time_limit"
        shaped = self.reward_mode == "shaped"
        # the potential only in shaped mode (evaluation envs skip it: it would be unused)
        potential = 0.0 if terminated or not shaped else self._phi(e)
        shaping = self.shaping_gamma * potential - self._potential if shaped else 0.0
        dense = self._dense(e) if shaped and any(self.dense_weights) else 0.0
        shaping += dense
        self._potential = potential
        if self.recording is not None:
            self.recording.add(self._step, red, blue, red_locks, blue_locks)
        info = self._info(e, red_locks, blue_locks, eval_reward, shaping)
        info["reward_dense"] = dense
        if terminated or truncated:
            info["descriptor"] = np.array(self._action_sum[1:3]) / self._step
            info["termination"] = cause
        return self._observe(e), eval_reward + shaping, terminated, truncated, info

    def _info(self, e: Engagement, red_locks: bool, blue_locks: bool, eval_reward: float,
              shaping: float) -> dict[str, Any]:
        return {
            "eval_reward": eval_reward, "reward_eval": eval_reward, "reward_shaping": shaping, "reward_dense": 0.0,
            "red_locks_blue": bool(red_locks), "blue_locks_red": bool(blue_locks),
            "red_lock_count": self._red_locks, "blue_lock_count": self._blue_locks,
            "range_m": e.range_m, "ata_deg": math.degrees(e.ata), "aa_deg": math.degrees(e.aspect),
        }

    def kinematics(self) -> tuple[Kinematics, Kinematics]:
        """Current (red, blue) kinematics, for scripted red pilots and tests."""
        return self._engagement.own, self._engagement.other

    @property
    def engagement(self) -> Engagement:
        """Red's view of the current geometry."""
        return self._engagement


def _four_finite(action) -> tuple[float, float, float, float]:
    """The action as four floats clipped to [-1, 1]; anything but four finite numbers is refused.

    A float array of shape (4,), the learners' action, skips ``np.asarray`` (a float32 value widens
    to the same float64 either way); ``math.isfinite`` on the four floats: ``np.isfinite(...).all()``
    alone costs 4 us a step (issue 30)."""
    if type(action) is np.ndarray and action.shape == (4,) and action.dtype.char in "fd":
        floats = action.tolist()
    else:
        try:
            values = np.asarray(action, np.float64)
        except (TypeError, ValueError):  # not numbers: refused below with the one-line reason
            values = np.empty(0)
        floats = values.tolist() if values.shape == (4,) else ()
    if not floats or not all(map(math.isfinite, floats)):
        raise ValueError(f"action must be 4 finite numbers, got {action!r}")
    return clip_volumes(floats)
