"""A finished run's rhythm, counted from its CSVs, next to the public code's rule for the same rounds.

    python bench/rhythm_check.py RUN_DIR [RUN_DIR ...]

The public code (``pdo/server.py``) exploits once and runs one diversity phase in every round
whose archive holds at least M agents and whose step count has reached ``start_exploit_timestep``
(here ``exploitation.start_steps``). For each round of ``rounds.csv`` that rule is applied to the
round's own ``env_steps`` and ``archive_size``; the table puts its counts beside what the run
did: exploitations carried out (``events.csv``), phases run and rounds skipped while a phase ran
(``diversifier/phases.csv``).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import yaml
from rich.console import Console
from rich.table import Table


def _rows(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def count(run_dir: Path) -> dict[str, int]:
    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    population, start = int(config["population"]), int(config["exploitation"]["start_steps"])
    rounds = _rows(run_dir / "rounds.csv")
    rule = [r for r in rounds if int(r["archive_size"]) >= population and int(r["env_steps"]) >= start]
    events = _rows(run_dir / "events.csv")
    phases = _rows(run_dir / "diversifier" / "phases.csv")
    diversity = bool(config["diversity"]["enabled"])
    return {
        "rounds": len(rounds),
        "rule: exploitations": len(rule) if config["exploitation"]["enabled"] else 0,
        "rule: phases": len(rule) if diversity else 0,
        "first round past the start": int(rule[0]["round"]) if rule else 0,
        "exploit commands (rounds.csv)": sum(r["exploit_learner"] != "" for r in rounds),
        "exploitations done (events.csv)": sum(e["event"] == "exploit" and e["detail"].startswith("round")
                                               for e in events),
        "exploitations failed / not done": sum(e["event"] in ("exploit_failed", "exploit_not_done") for e in events),
        "phases due (rounds.csv)": sum(r["diversify"] == "1" for r in rounds),
        "phases run (phases.csv)": len(phases),
        "rounds skipped while a phase ran": sum(int(p["rounds_skipped"]) for p in phases),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    args = parser.parse_args()
    counts = {run.name: count(run) for run in args.runs}
    table = Table(title="Rounds, exploitations and diversity phases: the run against the public code's rule")
    table.add_column("measure")
    for name in counts:
        table.add_column(name, justify="right")
    for key in next(iter(counts.values())):
        table.add_row(key, *(str(c[key]) for c in counts.values()))
    Console(width=160).print(table)


if __name__ == "__main__":
    main()
