"""pdo/records/run_dir.py owns every name of a run directory, a `pdo train` folder and an experiment folder:
what a build before it wrote is named there (so old folders still read), and what a run writes now
is named there (so no role writes a file behind its back)."""

import os
from pathlib import Path

import pdo
from pdo.records.run_dir import DiversifierDir, ExperimentDir, LearnerDir, RunDir, TrainDir

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = ROOT / "tests" / "data" / "run_dir_layout.txt"
PENDULUM = ROOT / "configs" / "smoke" / "pdo-pendulum.yaml"


def _properties(layout, root: Path) -> set[str]:
    """The relative path of each of ``layout``'s path properties, its sub-folders' included."""
    names = set()
    for name, attr in vars(type(layout)).items():
        if isinstance(attr, property):
            value = getattr(layout, name)
            if isinstance(value, LearnerDir | DiversifierDir):
                names |= {value.root.relative_to(root).as_posix()} | _properties(value, root)
            else:
                names.add(value.relative_to(root).as_posix())
    return names


def _named(kind: str, root: Path) -> set[str]:
    if kind == "run":
        run = RunDir(root)
        learners = set().union(*(_properties(run.learner(i), root) | {run.learner(i).root.relative_to(root).as_posix()}
                                 for i in range(4)))
        logs = {run.worker_log(role, i).relative_to(root).as_posix()
                for role in ("archive", "learner", "diversifier") for i in range(4)}
        return _properties(run, root) | learners | logs
    if kind == "train":
        return _properties(TrainDir(root), root)
    experiment = ExperimentDir(root)
    runs = {experiment.run("pendulum-pbt-s0").root.relative_to(root).as_posix(),
            experiment.run_log("pendulum-pbt-s0").relative_to(root).as_posix()}
    return _properties(experiment, root) | runs


def _layout() -> dict[str, list[str]]:
    sections: dict[str, list[str]] = {}
    for line in LAYOUT.read_text().splitlines():
        if line.startswith("["):
            current = sections.setdefault(line.strip("[]"), [])
        elif line and not line.startswith("#"):
            current.append(line)
    return sections


def _written(root: Path) -> set[str]:
    """Every file and empty folder under ``root``, a TensorBoard folder and the archive's as one name."""
    found = set()
    for dirpath, dirs, files in os.walk(root):
        here = Path(dirpath).relative_to(root)
        if here.name in ("tb", "archive") and here.parts:
            found.add(here.as_posix())
            dirs.clear()
            continue
        found |= {(here / d).as_posix() for d in dirs if not any((Path(dirpath) / d).iterdir())}
        found |= {(here / f).as_posix() for f in files}
    return found


def test_every_name_an_older_build_wrote_is_named(tmp_path):
    layout = _layout()
    assert set(layout) == {"run", "train", "experiment"} and sum(map(len, layout.values())) > 40
    for kind, paths in layout.items():
        missing = set(paths) - _named(kind, tmp_path)
        assert missing == set(), (kind, sorted(missing))


def test_a_serial_run_writes_only_names_the_run_dir_owns(tmp_path):
    run_dir = tmp_path / "run"
    pdo.run(PENDULUM, mode="serial", overrides=["budget.env_steps_per_learner=256", "env.eval_episodes=1"],
            run_dir=run_dir)
    written = _written(run_dir)
    assert written - _named("run", run_dir) == set()
    paths = RunDir(run_dir)
    for path in (paths.config, paths.summary, paths.metrics, paths.rounds, paths.events, paths.archive,
                 paths.learner(1).checkpoint, paths.learner(0).submissions, paths.diversifier.phases):
        assert path.exists(), path
    assert [d.root.name for d in paths.learner_dirs()] == ["0", "1"]
    assert pdo.load_run(run_dir).summary is not None  # the public reader finds what the runner wrote
