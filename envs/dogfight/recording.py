"""Recorded dogfight episodes: a 3-D trajectory picture and Tacview's ACMI text export."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .geometry import Kinematics, ned_to_geodetic


@dataclass
class EpisodeRecording:
    """Per decision step: positions (NED, m), attitudes (rad) and lock flags of both aircraft."""

    origin: tuple[float, float]
    dt: float  # seconds between decision steps
    steps: list[int] = field(default_factory=list)
    red: list[np.ndarray] = field(default_factory=list)  # (north, east, down, roll, pitch, heading)
    blue: list[np.ndarray] = field(default_factory=list)
    red_locks: list[bool] = field(default_factory=list)
    blue_locks: list[bool] = field(default_factory=list)

    def add(self, step: int, red: Kinematics, blue: Kinematics, red_locks: bool, blue_locks: bool) -> None:
        self.steps.append(step)
        for store, k in ((self.red, red), (self.blue, blue)):
            store.append(np.array([*k.position, k.roll, k.pitch, k.heading]))
        self.red_locks.append(bool(red_locks))
        self.blue_locks.append(bool(blue_locks))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return np.array(self.red), np.array(self.blue), np.array(self.red_locks), np.array(self.blue_locks)


def plot_trajectories(recording: EpisodeRecording, path: str | Path, title: str = "") -> Path:
    """Red and blue paths in 3-D (east, north, altitude in km), lock segments highlighted."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    red, blue, red_locks, blue_locks = recording.arrays()
    figure = plt.figure(figsize=(7, 6))
    axes = figure.add_subplot(projection="3d")
    for track, locked, colour, label in ((red, red_locks, "tab:red", "red"), (blue, blue_locks, "tab:blue", "blue")):
        east, north, alt = track[:, 1] / 1e3, track[:, 0] / 1e3, -track[:, 2] / 1e3
        axes.plot(east, north, alt, color=colour, linewidth=1.0, label=label)
        axes.scatter(east[:1], north[:1], alt[:1], color=colour, marker="o", s=25)
        if locked.any():
            axes.scatter(east[locked], north[locked], alt[locked], color=colour, s=6, alpha=0.9,
                         edgecolors="black", linewidths=0.2, label=f"{label} locks")
    axes.set_xlabel("east (km)")
    axes.set_ylabel("north (km)")
    axes.set_zlabel("altitude (km)")
    axes.set_title(title or f"{len(recording.steps)} steps, red locks {red_locks.sum()}, blue locks {blue_locks.sum()}")
    axes.legend(loc="upper left")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return Path(path)


def to_acmi(recording: EpisodeRecording, path: str | Path, reference_time: str = "2026-01-01T00:00:00Z") -> Path:
    """Write Tacview's ACMI 2.1 text format (``T=lon|lat|alt|roll|pitch|yaw``, degrees and metres)."""
    lines = ["FileType=text/acmi/tacview", "FileVersion=2.1", f"0,ReferenceTime={reference_time}",
             "0,Title=PDO dogfight", "0,ReferenceLongitude=0", "0,ReferenceLatitude=0"]
    red, blue, _, _ = recording.arrays()
    objects = (("101", red, "Red", "Red"), ("102", blue, "Blue", "Blue"))
    for index, step in enumerate(recording.steps):
        lines.append(f"#{step * recording.dt:.2f}")
        for object_id, track, colour, coalition in objects:
            north, east, down, roll, pitch, heading = track[index]
            lat, lon = ned_to_geodetic(north, east, recording.origin)
            transform = (f"{lon:.7f}|{lat:.7f}|{-down:.1f}|{math.degrees(roll):.1f}|{math.degrees(pitch):.1f}|"
                         f"{math.degrees(heading) % 360:.1f}")
            header = f",Name=F-16C,Type=Air+FixedWing,Color={colour},Coalition={coalition}" if index == 0 else ""
            lines.append(f"{object_id},T={transform}{header}")
    Path(path).write_text("\n".join(lines) + "\n")
    return Path(path)
