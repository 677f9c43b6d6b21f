"""The report's compute table (pdo/reports/compute.py): wall hours, CPU core-hours, held core-hours."""

from __future__ import annotations

import json

from test_report import CURVES_RUNS, CURVES_SPEC, FAST, _fabricate, _table_row

from pdo.experiments.status import Progress
from pdo.records.summary import Summary
from pdo.reports import report


def test_the_compute_table_adds_each_methods_runs(tmp_path):
    out = tmp_path / "fab"
    runs = dict(CURVES_RUNS)
    runs["hopper-ppg-s1"] = dict(runs["hopper-ppg-s1"], finished=False)  # unfinished: not counted
    _fabricate(out, CURVES_SPEC, runs)  # every summary: wall_s 12.5
    for name, cpu in (("hopper-pbt-s0", 3600.0), ("hopper-pbt-s1", 1800.0), ("hopper-pdo-s0", 720.0)):
        path = out / "runs" / name / "summary.json"
        Summary.model_validate_json(path.read_text()).model_copy(update={"cpu_s": cpu}).save(path.parent)
    progress = Progress({name: "done" for name in runs}, attempts=dict.fromkeys(runs, 1),
                        cores={name: [0, 1] for name in runs})
    progress.cores["hopper-pdo-s1"] = [0, 1, 2, 3]
    del progress.cores["hopper-ppg-s0"]  # an older runner's run: its cores unknown
    progress.save(out / "status.json")
    assert json.loads((out / "status.json").read_text())["hopper-pdo-s1"]["cores"] == [0, 1, 2, 3]
    assert report.main([str(out), *FAST]) == 0
    section = (out / "report.md").read_text().split("## Compute", 1)[1]
    hour = 12.5 / 3600
    assert _table_row(section, "pbt") == ["2", f"{2 * hour:.2f}", "1.50", f"{2 * 2 * hour:.2f}"]
    assert _table_row(section, "pdo") == ["2", f"{2 * hour:.2f}", "–", f"{(2 + 4) * hour:.2f}"]  # pdo-s1: no cpu_s
    assert _table_row(section, "ppg") == ["1", f"{hour:.2f}", "–", "–"]  # s1 unfinished, s0's cores unknown
    assert _table_row(section, "all") == ["5", f"{5 * hour:.2f}", "–", "–"]  # some method lacks each
    progress.attempts["hopper-pbt-s1"] = 2  # resumed: its cpu_s is its last session's only
    progress.save(out / "status.json")
    assert report.main([str(out), *FAST]) == 0
    section = (out / "report.md").read_text().split("## Compute", 1)[1]
    assert _table_row(section, "pbt")[2] == "–"


def test_a_status_file_keeps_the_cores_across_sessions(tmp_path):
    path = tmp_path / "status.json"
    Progress({"a": "done", "b": "pending"}, attempts={"a": 1}, exits={"a": [0]}, cores={"a": [1]}).save(path)
    again = Progress.load(path, {"a": "done", "b": "pending"})
    assert again.cores == {"a": [1]} and again.exits["a"] == [0]
