"""pdo/config/methods.py: one row per method, and nothing else in the package branches on a method's name."""

import re
import typing
from pathlib import Path

import pytest

from pdo.config import Method, RunConfig
from pdo.config.methods import METHODS, method_row

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ("pdo", "coordinator", "learner", "diversifier", "archive_service", "envs")
#: a comparison of a method with a name, or a membership test of it in a tuple of names or in a
#: *_METHODS tuple (a report grouping runs by their method entry compares with a variable: allowed)
BRANCH = re.compile(r"\.method\s*(==\s*[\"']|!=\s*[\"']|in\s*\(\s*[\"']|in\s+[A-Z_]+_METHODS)")


def test_the_table_has_a_row_for_every_method_the_config_accepts():
    assert set(METHODS) == set(typing.get_args(Method))
    assert all(row.name == name for name, row in METHODS.items())
    with pytest.raises(ValueError, match="unknown method 'ppo2'"):
        method_row("ppo2")


def test_each_row_says_what_the_paper_and_the_baselines_do():
    assert [n for n, r in METHODS.items() if r.diversity_phase] == ["pdo"]
    assert [n for n, r in METHODS.items() if r.lockstep] == ["dvd", "dse_ucb", "edo_cs"]
    assert [n for n, r in METHODS.items() if r.exploit_all] == ["edo_cs"]
    assert [n for n, r in METHODS.items() if not r.population] == ["ppo", "ppg"]
    assert all(r.serial == (not r.lockstep) for r in METHODS.values())  # the lockstep needs the processes' hub
    assert method_row("ddes").learner == "ddes" and method_row("ppg").learner == "ppg"


def test_the_configs_method_rules_come_from_the_rows():
    with pytest.raises(ValueError, match=r"method pbt needs diversity.enabled: false \(pbt is pdo without"):
        RunConfig(method="pbt", population=2, diversity={"enabled": True})
    with pytest.raises(ValueError, match=r"method pdo needs diversity\.enabled: true"):
        RunConfig(method="pdo", population=2, diversity={"enabled": False})
    with pytest.raises(ValueError, match=r"method ppg needs learner\.algo: ppg"):
        RunConfig(method="ppg", population=1, learner={"algo": "ppo"}, diversity={"enabled": False},
                  exploitation={"enabled": False})
    with pytest.raises(ValueError, match="method dvd trains a population jointly"):
        RunConfig(method="dvd", population=1, max_population=1)


def test_no_module_outside_the_table_branches_on_a_method_name():
    offenders = [f"{path.relative_to(ROOT)}:{n}: {line.strip()}"
                 for folder in PACKAGE for path in sorted((ROOT / folder).rglob("*.py"))
                 if path.name != "methods.py"
                 for n, line in enumerate(path.read_text().splitlines(), 1)
                 if BRANCH.search(line)]
    assert offenders == []
