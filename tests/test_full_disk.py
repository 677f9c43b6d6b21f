"""A full disk is a pause, not an end (issue 29, item 4): a real, small tmpfs filled with a filler file.

The learners hold what they cannot write in memory and submit it from there; the end of a run
writes summary.json even when a figure cannot be saved. Mounting needs root (CAP_SYS_ADMIN):
elsewhere these tests are skipped with the reason.
"""

import contextlib
import io
import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh
from rich.console import Console

from pdo.archive_service import load_archive
from pdo.archive_service.service import ArchiveService
from pdo.config import RunConfig, ZenohConfig
from pdo.config.loader import load_config
from pdo.coordinator.run import Coordinator
from pdo.learner.state import load_checkpoint
from pdo.learner.worker import LearnerWorker
from pdo.records.run_dir import SUMMARY as SUMMARY_FILE
from pdo.records.run_dir import RunDir
from pdo.records.runlog import RunLog, read_rows
from pdo.records.summary import Summary
from pdo.wire import access
from pdo.wire.bus import LocalBus
from pdo.wire.keys import RunKeys
from pdo.wire.transport import TransportError, open_client, request_json
from pdo.wire.wiring import connect

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke" / "pdo-pendulum.yaml"
CONFIG = RunConfig(
    run_id="fulldisk", method="pbt", population=1, diversity={"enabled": False},
    env={"id": "Pendulum-v1", "num_envs": 2, "eval_episodes": 1},
    learner={"eval_interval": 1, "ppo": {"num_steps": 32, "minibatch_size": 32, "update_epochs": 1,
                                         "hidden_sizes": [8]}},
    archive={"kind": "priority", "capacity": 16}, budget={"env_steps_per_learner": 10**6},
    logging={"tensorboard": True, "progress": False},  # TensorBoard too: its writer must not end the learner
)


@pytest.fixture
def small_disk(tmp_path):
    """Mount a tmpfs of ``size_mb`` at a fresh folder; unmounted at the end."""
    mounted = []

    def mount(size_mb: int) -> Path:
        where = tmp_path / f"disk{len(mounted)}"
        where.mkdir()
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_mb}m", "tmpfs", str(where)],
                              capture_output=True, text=True)
        if done.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here (needs root): {done.stderr.strip() or done.returncode}")
        mounted.append(where)
        return where

    yield mount
    for where in reversed(mounted):
        if subprocess.run(["umount", str(where)], capture_output=True).returncode != 0:
            subprocess.run(["umount", "-l", str(where)], capture_output=True)  # a process still holds a file


def fill(disk: Path) -> Path:
    """Write a filler file until the disk takes not one byte more."""
    filler = disk / "filler"
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT | os.O_APPEND)
    try:
        for chunk in (1 << 20, 1 << 12, 1):
            with contextlib.suppress(OSError):
                while True:
                    os.write(fd, b"\0" * chunk)
    finally:
        os.close(fd)
    return filler


def _latest_status(reports):
    return max(reports.statuses.snapshot().values(), key=lambda s: s.time)


def test_a_learner_holds_what_it_cannot_write_and_loses_nothing_once_the_disk_is_back(small_disk):
    """The reproduced defect: the pending file's ENOSPC ended the learner (exit 1, its restarts spent)."""
    disk = small_disk(16)
    keys = RunKeys(CONFIG.run_id)
    bus = LocalBus()
    archive = ArchiveService(CONFIG, disk, bus)
    reports = connect(bus, "coordinator", keys, handlers={"status": lambda *_: None, "join": lambda *_: None})
    worker = LearnerWorker(CONFIG, 0, disk, bus, deterministic_ids=True)
    pending = disk / "learners" / "0" / "pending"
    try:
        worker.begin()
        assert [e.id for e in archive.book.archive] == ["l0-0"]

        filler = fill(disk)
        for _ in range(2):  # two evaluations on the full disk: held in memory, the archive cannot store them
            assert worker.iterate()
        assert list(worker.unsaved) == ["l0-64", "l0-128"] and not list(pending.glob("*.msg"))
        assert [e.id for e in archive.book.archive] == ["l0-0"]
        status = _latest_status(reports)
        assert status.env_steps == 128 and "No space left on device" in status.disk_error

        # the disk comes back while the archive is away (restarting): everything held goes to pending/,
        # then the checkpoint of the latest evaluation, so a kill now loses nothing
        filler.unlink()
        archive.close()
        assert worker.iterate()
        assert sorted(p.stem for p in pending.glob("*.msg")) == ["l0-128", "l0-192", "l0-64"]
        assert not worker.unsaved and _latest_status(reports).disk_error is None
        checkpoint = load_checkpoint(disk / "learners" / "0" / "last.safetensors")
        assert int(checkpoint["counters.env_steps"]) == 192
    finally:
        worker.close()  # killed here: nothing is flushed on the way out

    archive = ArchiveService(CONFIG, disk, bus)
    restarted = LearnerWorker(CONFIG, 0, disk, bus, deterministic_ids=True)
    try:
        assert restarted.restarted and restarted.learner.env_steps == 192
        assert restarted.iterate()
        ids = {"l0-0", "l0-64", "l0-128", "l0-192", "l0-256"}
        assert {e.id for e in archive.book.archive} == ids  # each evaluated agent, once
        recorded = [r["id"] for r in read_rows(disk / "learners" / "0" / "submissions.csv")]
        assert sorted(recorded) == sorted(ids)  # each acknowledgement recorded once
        assert not list(pending.glob("*.msg"))
    finally:
        restarted.close()
        archive.close()
        reports.close()
        bus.close()


class _EmptyOnFirstSummaryFailure(logging.Handler):
    """The disk comes back just after summary.json's first try failed, as a full disk's owner frees it."""

    def __init__(self, filler: Path) -> None:
        super().__init__()
        self.filler, self.lines = filler, []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(record.getMessage())
        if SUMMARY_FILE in record.getMessage() and self.filler.exists():
            self.filler.unlink()


def test_the_end_of_a_run_writes_its_summary_when_no_figure_can_be_saved(small_disk, free_port):
    """The reproduced defect: finish_figures raised OSError in savefig; a traceback and no summary.json."""
    run_dir = small_disk(8) / "run"
    config = load_config(SMOKE, [f"zenoh.listen=[tcp/127.0.0.1:{free_port}]", "run_id=fulldisk-end"])
    coordinator = Coordinator(config, run_dir, local_learners=False, local_services=False,
                              console=Console(file=io.StringIO()))
    handler = _EmptyOnFirstSummaryFailure(fill(run_dir.parent))
    logging.getLogger("pdo").addHandler(handler)
    try:
        summary = coordinator._finish()
    finally:
        logging.getLogger("pdo").removeHandler(handler)
        coordinator.close()
    assert Summary.load(run_dir) == summary and summary.figures == []
    assert not (run_dir / "metrics.png").exists()  # no partial file left behind
    figure_lines = [line for line in handler.lines if "figure" in line and "not saved" in line]
    assert len(figure_lines) == 1 and "No space left on device" in figure_lines[0]
    assert any("not written (try 1 of 5)" in line for line in handler.lines)


def test_a_summary_that_never_can_be_written_is_logged_not_raised(small_disk, caplog):
    disk = small_disk(1)
    fill(disk)
    summary = Summary(run_id="x", method="pdo", mode="processes", run_dir=str(disk))
    with caplog.at_level(logging.WARNING, logger="pdo.records.summary"):
        assert summary.save_retrying(disk, attempts=2, wait_s=0.0) is None
    assert [r.levelname for r in caplog.records] == ["WARNING", "ERROR"]
    assert not (disk / SUMMARY_FILE).exists()


def test_tensorboard_scalars_that_cannot_be_written_are_dropped_not_raised(small_disk, caplog):
    """tensorboard's writer thread dies on ENOSPC, and every later add_scalar raised it in the learner."""
    disk = small_disk(1)
    runlog = RunLog(disk / "progress.csv", ("step",), disk / "tb")
    runlog.scalars({"x": 0.0}, 0)
    time.sleep(0.5)  # the event file's first flush
    fill(disk)
    deadline = time.monotonic() + 60.0
    step = 0
    # the writer flushes in the background: its failure shows at a later scalar
    while "TensorBoard write(s) failed" not in caplog.text:
        assert time.monotonic() < deadline, "the TensorBoard writer never failed"
        step += 1
        runlog.write({"step": step}, step=step)
        runlog.scalars({"x": float(step)}, step)
        time.sleep(0.05)
    runlog.scalars({"x": 1.0}, step + 1)  # dropped quietly until a fresh event file is due
    assert runlog.tb_dropped == 1
    runlog.close()


# ---------------------------------------------------------------------- the whole run


def _coordinator(run_dir: Path, port: int) -> subprocess.Popen:
    command = [sys.executable, "-m", "pdo.cli", "run", str(SMOKE), "--run-dir", str(run_dir),
               f"--set=zenoh.listen=[tcp/127.0.0.1:{port}]", f"--set=run_id=fulldisk-{port}",
               "--set=logging.min_free_disk_mb=1"]
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=dict(os.environ, COLUMNS="200"))


def _viewer(run_dir: Path, port: int, deadline_s: float = 300.0) -> zenoh.Session:
    """The run's viewer, once the coordinator's router is up and has written the credentials."""
    deadline = time.monotonic() + deadline_s
    while True:
        try:
            login = access.load_login(RunDir(run_dir).credentials, "viewer")
            return open_client(ZenohConfig(), [f"tcp/127.0.0.1:{port}"], login)
        except (OSError, ValueError, zenoh.ZError):
            if time.monotonic() > deadline:
                raise
            time.sleep(1.0)


def _poll(session, key: str, check, deadline_s: float) -> dict:
    deadline = time.monotonic() + deadline_s
    while time.monotonic() < deadline:
        with contextlib.suppress(TransportError):
            data = request_json(session, key, timeout=5.0)
            if check(data):
                return data
        time.sleep(0.5)
    raise AssertionError(f"{key} never answered as expected")


def _learners(status: dict) -> list[dict]:
    return [a for a in status["actors"] if a["role"] == "learner"]


@pytest.mark.slow
@pytest.mark.long  # about 25 s on the 2-core machine when it is otherwise idle: outside the default suite
def test_a_run_whose_disk_fills_mid_run_pauses_then_finishes_and_loses_nothing(small_disk, free_port):
    """Issue 29's scenario: the run directory's disk filled while the learners train, emptied later."""
    disk = small_disk(64)
    run_dir = disk / "run"
    coordinator = _coordinator(run_dir, free_port)
    session = None
    keys = RunKeys(f"fulldisk-{free_port}")
    try:
        session = _viewer(run_dir, free_port)
        _poll(session, keys.archive_stats, lambda d: d["num_submissions"] >= 2, 300.0)
        filler = fill(disk)
        full_at = time.monotonic()
        # every learner reports the disk, alive and never restarted, in pdo status (JSON and table)
        status = _poll(session, keys.coordinator_status,
                       lambda d: _learners(d) and all(a.get("disk_error") for a in _learners(d)), 120.0)
        table = subprocess.run([sys.executable, "-m", "pdo.cli", "status", "--connect",
                                f"tcp/127.0.0.1:{free_port}", "--run-dir", str(run_dir)],
                               capture_output=True, text=True, timeout=120).stdout
        time.sleep(5.0)
        during = _poll(session, keys.coordinator_status, lambda d: True, 30.0)
        filler.unlink()
        full_s = time.monotonic() - full_at
        after = _poll(session, keys.coordinator_status, lambda d: not any(a.get("disk_error") for a in _learners(d)),
                      120.0)
        output, _ = coordinator.communicate(timeout=600)
    finally:
        if session is not None:
            session.close()
        if coordinator.returncode is None:  # failed: stop the run, show how it went
            coordinator.send_signal(signal.SIGTERM)
            print(coordinator.communicate(timeout=120)[0][-6000:])
    assert coordinator.returncode == 0 and "Traceback" not in output, output
    assert all("No space left on device" in a["disk_error"] for a in _learners(status)), status
    assert "holds its submissions until they are stored" in output  # the coordinator's warning
    assert "warning: learner" in table and "it trains on and retries" in table, table
    assert all(a["alive"] for snapshot in (status, during) for a in _learners(snapshot)), (status, during)
    assert all(a["restarts"] == 0 for snapshot in (status, during, after) for a in _learners(snapshot)), after
    summary = json.loads((run_dir / SUMMARY_FILE).read_text())
    assert summary["complete"], summary
    # every acknowledged submission is in the final archive, or was beaten in its cell on merit
    final = {e.id: e for e in load_archive(run_dir / "archive" / "archive.pdoa")}
    cells = {e.cell: e.fitness for e in final.values()}
    acknowledged = [r for i in range(2) for r in read_rows(run_dir / "learners" / str(i) / "submissions.csv")]
    lost = [r["id"] for r in acknowledged if r["inserted"] == "1" and r["id"] not in final
            and cells.get(int(r["cell"]), float("-inf")) < float(r["fitness"])]
    assert acknowledged and lost == []
    # and every evaluation was acknowledged, those made on the full disk too: one each iteration, and round 1
    config = load_config(SMOKE)
    iteration = config.env.num_envs * config.learner.ppo.num_steps
    evaluated_at = list(range(0, config.budget.env_steps_per_learner + 1, iteration))
    for index in range(2):
        rows = read_rows(run_dir / "learners" / str(index) / "submissions.csv")
        assert sorted(int(r["env_steps"]) for r in rows) == evaluated_at, rows
    assert not [p for i in range(2) for p in (run_dir / "learners" / str(i) / "pending").glob("*.msg")]
    waited = "the run waits up to" in output  # the learners reached their budget on the full disk
    print(f"full disk for {full_s:.1f} s; {len(acknowledged)} acknowledged, {len(final)} elites, lost {len(lost)}; "
          f"the end waited for the disk: {waited}; wall {summary['wall_s']:.0f} s")


def test_the_archive_answers_not_stored_when_its_recovery_snapshot_cannot_be_written_either(small_disk):
    """The archive's commit failed on a full disk while a background snapshot's journal was still set
    aside: reloading what the disk holds then tried to fold it into a snapshot, which raised again, and
    the senders got 'internal error: OSError' (the learners kept retrying only by chance). Now the
    batch is answered 'not stored', the set-aside journal stays for the next snapshot, nothing is lost."""
    from pdo.agent.schema import AgentSchema
    from pdo.archive_service.book import PREVIOUS_JOURNAL_NAME, ArchiveBook
    from pdo.wire.protocol import AgentSubmission, EliteInfo, ErrorReply, SubmitReply, tensor_dict

    config = CONFIG.model_copy(update={"archive": CONFIG.archive.model_copy(update={"capacity": 64})})
    schema = AgentSchema.for_run(config)

    def agent(name: str, fitness: float) -> AgentSubmission:
        return AgentSubmission(request_id=name, info=EliteInfo(id=name, fitness=fitness, descriptor=None),
                               state=tensor_dict(schema.example()))

    disk = small_disk(16)
    book = ArchiveBook(config.archive, disk / "archive", schema=schema)
    assert all(isinstance(r, SubmitReply) for r in book.submit_many([agent("a", 1.0), agent("b", 2.0)]))
    book.begin_snapshot()  # the journal moved aside; the snapshot's thread has not written it yet
    assert (disk / "archive" / PREVIOUS_JOURNAL_NAME).exists()
    filler = fill(disk)
    replies = book.submit_many([agent("c", 3.0)])
    assert [type(r) for r in replies] == [ErrorReply] and "not stored" in replies[0].error, replies
    filler.unlink()
    assert isinstance(book.submit_many([agent("c", 3.0)])[0], SubmitReply)
    book.close()
    assert sorted(e.id for e in ArchiveBook.read(config.archive, disk / "archive").elites()) == ["a", "b", "c"]
