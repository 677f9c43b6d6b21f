"""An experiment's status.json: what the runner knows of each run across sessions (one owner: the
runner writes it, ``pdo report`` reads it)."""

from __future__ import annotations

import contextlib
import json
from dataclasses import dataclass, field
from pathlib import Path

from pdo.records.files import atomic_write_bytes


@dataclass
class Progress:
    """What the runner knows of each run; saved as status.json for a reader of the folder."""

    state: dict[str, str] = field(default_factory=dict)
    attempts: dict[str, int] = field(default_factory=dict)
    exits: dict[str, list[int]] = field(default_factory=dict)
    cores: dict[str, list[int]] = field(default_factory=dict)  # the latest attempt's, for the report's core-hours

    @classmethod
    def load(cls, path: Path, states: dict[str, str]) -> Progress:
        """Attempts and exits of earlier sessions (status.json), with the states as the folders say."""
        progress = cls(dict(states))
        with contextlib.suppress(OSError, ValueError, TypeError, AttributeError):
            for name, entry in json.loads(path.read_text()).items():
                if name in states:
                    progress.attempts[name] = int(entry.get("attempts", 0))
                    progress.exits[name] = [int(code) for code in entry.get("exits", [])]
                    if entry.get("cores"):
                        progress.cores[name] = [int(core) for core in entry["cores"]]
        return progress

    def save(self, path: Path) -> None:
        data = {name: {"state": state, "attempts": self.attempts.get(name, 0), "exits": self.exits.get(name, []),
                       **({"cores": self.cores[name]} if name in self.cores else {})}
                for name, state in self.state.items()}
        atomic_write_bytes(path, (json.dumps(data, indent=2) + "\n").encode())
