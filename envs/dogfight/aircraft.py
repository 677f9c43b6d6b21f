"""One JSBSim F-16 in the arena: initial conditions, the 4-volume action, and its kinematics.

Facts this relies on (jsbsim 1.3.3): JSBSIM_DEBUG must be 0 before the first FGFDMExec or the
banner prints; ``load_model`` returns False instead of raising; after ``run_ic`` the gear is
down and the engine off; ``fcs/throttle-cmd-norm`` 0.5 is full military power (above it,
afterburner); the speedbrake deploys only at exactly 1.0; a negative elevator command pulls
the nose up; geodetic latitude throughout (geocentric would be an 18 km error).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

os.environ.setdefault("JSBSIM_DEBUG", "0")
import jsbsim

from .geometry import Kinematics, geodetic_to_ned, ned_to_geodetic

FT = 0.3048
#: the action's brake-and-throttle volume below this deploys the speedbrake (and idles).
BRAKE_THRESHOLD = -0.5
_IC_KEYS = ("north_m", "east_m", "alt_m", "heading_deg", "speed_mps")


@dataclass(frozen=True)
class InitialCondition:
    """A start in the arena frame: position (m), altitude (m), heading (deg), true airspeed (m/s)."""

    north_m: float
    east_m: float
    alt_m: float
    heading_deg: float
    speed_mps: float

    def __post_init__(self) -> None:
        for key in _IC_KEYS:
            value = getattr(self, key)
            if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
                raise ValueError(f"{key} must be a finite number, got {value!r}")
        if not 0.0 < self.alt_m < 20_000.0:
            raise ValueError(f"alt_m must lie in (0, 20000), got {self.alt_m}")
        if not 60.0 <= self.speed_mps <= 600.0:
            raise ValueError(f"speed_mps must lie in [60, 600], got {self.speed_mps}")

    @classmethod
    def from_options(cls, options: Any, who: str) -> InitialCondition:
        if not isinstance(options, dict):
            raise ValueError(f"options[{who!r}] must be a dict with {', '.join(_IC_KEYS)}")
        unknown, missing = set(options) - set(_IC_KEYS), set(_IC_KEYS) - set(options)
        if unknown or missing:
            raise ValueError(f"options[{who!r}]: unknown keys {sorted(unknown)}, missing keys {sorted(missing)}")
        return cls(**{k: options[k] for k in _IC_KEYS})


def controls_from_action(action) -> tuple[float, float, float, float, float]:
    """4-D action in [-1, 1] -> (throttle, speedbrake, elevator, aileron, rudder) commands.

    Volume 0 is brake-and-throttle: throttle = (a + 1) / 2, so 0 is military power and above
    it afterburner; below ``BRAKE_THRESHOLD`` the speedbrake deploys (it works only at 1.0).
    Volumes 1-3 go straight to the elevator (negative pulls the nose up), aileron (a roll-rate
    command) and rudder.
    """
    return _controls(*clip_volumes(action))


def clip_volumes(action) -> tuple[float, float, float, float]:
    """The four volumes as floats clipped to [-1, 1] (no check: the env checks an action first)."""
    v0, v1, v2, v3 = action  # unrolled: this runs twice an env step (issue 30)
    return (min(1.0, max(-1.0, float(v0))), min(1.0, max(-1.0, float(v1))), min(1.0, max(-1.0, float(v2))),
            min(1.0, max(-1.0, float(v3))))


def _controls(brake_throttle: float, elevator: float, aileron: float,
              rudder: float) -> tuple[float, float, float, float, float]:
    return (0.5 * (brake_throttle + 1.0), 1.0 if brake_throttle < BRAKE_THRESHOLD else 0.0, elevator, aileron,
            rudder)


class Aircraft:
    """A JSBSim FDM rebuilt on every reset (resetting one in place is not bit-reproducible)."""

    _STATE = ("position/lat-geod-deg", "position/long-gc-deg", "position/h-sl-meters",
              "velocities/v-north-fps", "velocities/v-east-fps", "velocities/v-down-fps",
              "attitude/phi-rad", "attitude/theta-rad", "attitude/psi-rad",
              "velocities/p-rad_sec", "velocities/q-rad_sec", "velocities/r-rad_sec")
    _CONTROLS = ("fcs/throttle-cmd-norm", "fcs/speedbrake-cmd-norm", "fcs/elevator-cmd-norm",
                 "fcs/aileron-cmd-norm", "fcs/rudder-cmd-norm")

    def __init__(self, ic: InitialCondition, origin: tuple[float, float], sim_hz: float = 60.0,
                 model: str = "f16", fuel_fraction: float = 1.0) -> None:
        self.origin = origin
        fdm = jsbsim.FGFDMExec(jsbsim.get_default_root_dir())
        if not fdm.load_model(model):
            raise RuntimeError(f"JSBSim could not load the aircraft model {model!r}")
        fdm.set_dt(1.0 / sim_hz)
        lat, lon = ned_to_geodetic(ic.north_m, ic.east_m, origin)
        for key, value in {
            "ic/lat-geod-deg": lat, "ic/long-gc-deg": lon, "ic/h-sl-ft": ic.alt_m / FT,
            "ic/psi-true-deg": ic.heading_deg, "ic/vt-fps": ic.speed_mps / FT,
            "ic/phi-deg": 0.0, "ic/theta-deg": 0.0, "ic/gamma-deg": 0.0,
        }.items():
            fdm[key] = value
        if not fdm.run_ic():
            raise RuntimeError("JSBSim refused the initial conditions")
        fdm["gear/gear-cmd-norm"] = 0.0
        fdm["gear/gear-pos-norm"] = 0.0
        fdm["propulsion/set-running"] = -1
        self._fill_tanks(fdm, fuel_fraction)
        self.fdm = fdm
        manager = fdm.get_property_manager()
        # bound methods, unpacked where they are called: a list comprehension over the nodes costs
        # 0.4 us more a read (issue 30)
        self._read_state = tuple(manager.get_node(name).get_double_value for name in self._STATE)
        self._write_controls = tuple(manager.get_node(name).set_double_value for name in self._CONTROLS)
        self.apply(np.array([0.0, 0.0, 0.0, 0.0]))

    @staticmethod
    def _fill_tanks(fdm, fraction: float) -> None:
        """The model starts 43% full, about 4 minutes at afterburner: less than one episode."""
        if not 0.0 < fraction <= 1.0:
            raise ValueError(f"fuel_fraction must lie in (0, 1], got {fraction}")
        manager = fdm.get_property_manager()
        tank = 0
        while manager.hasNode(f"propulsion/tank[{tank}]/pct-full"):
            contents = fdm[f"propulsion/tank[{tank}]/contents-lbs"]
            percent = fdm[f"propulsion/tank[{tank}]/pct-full"]
            if percent > 0:  # only the tanks the model fills (the external ones start empty)
                fdm[f"propulsion/tank[{tank}]/contents-lbs"] = fraction * contents * 100.0 / percent
            tank += 1

    def apply(self, action) -> None:
        """The 4-volume action, clipped to [-1, 1] (see :func:`controls_from_action`)."""
        self.apply_clipped(*clip_volumes(action))

    def apply_clipped(self, brake_throttle: float, elevator: float, aileron: float, rudder: float) -> None:
        """:meth:`apply` for four floats already in [-1, 1] (the env's path: it clipped them)."""
        throttle, speedbrake, elevator, aileron, rudder = _controls(brake_throttle, elevator, aileron, rudder)
        set_throttle, set_speedbrake, set_elevator, set_aileron, set_rudder = self._write_controls
        set_throttle(throttle)
        set_speedbrake(speedbrake)
        set_elevator(elevator)
        set_aileron(aileron)
        set_rudder(rudder)

    def run(self) -> None:
        self.fdm.run()

    def kinematics(self) -> Kinematics:
        lat, lon, alt, v_north, v_east, v_down, roll, pitch, heading, p, q, r = self._read_state
        return Kinematics(geodetic_to_ned(lat(), lon(), alt(), self.origin), (v_north() * FT, v_east() * FT,
                          v_down() * FT), roll(), pitch(), heading(), (p(), q(), r()))
