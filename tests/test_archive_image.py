"""The archive live (issue 28, item 5): its picture from an elite listing (pure), and a run that draws
it into TensorBoard's Images tab at the archive scalars' env steps and into RUN_DIR/archive-live.png,
which `pdo status` names, in both modes."""

import io
import json
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from PIL import Image
from rich.console import Console
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

import pdo
from pdo.archive_service.book import ArchiveBook
from pdo.cli import app as cli
from pdo.config.loader import load_config
from pdo.coordinator import live_archive
from pdo.coordinator.live_archive import heading
from pdo.records.archive_image import ORIGIN_COLOURS, TAGS, archive_picture, grid_values, png_bytes
from pdo.records.run_dir import ARCHIVE_LIVE_PNG as LIVE_PNG
from pdo.records.runlog import read_rows
from pdo.wire.bus import TransportError
from pdo.wire.protocol import EliteInfo, EliteListing

SMOKE = Path(__file__).resolve().parents[1] / "configs" / "smoke" / "pdo-pendulum.yaml"
WHITE = (255, 255, 255)


def _grid(dims, cells: dict[int, float]) -> dict:
    return {"kind": "grid", "dims": dims,
            "elites": [{"id": f"e{c}", "fitness": f, "cell": c, "origin": "reward"} for c, f in cells.items()]}


def _cell_centre(picture, rows: int, cols: int, row: int, col: int) -> tuple[int, ...]:
    left, top, right, bottom = picture.plot_box
    x = int(left + (col + 0.5) * (right - left) / cols)
    y = int(top + (row + 0.5) * (bottom - top) / rows)
    return tuple(int(v) for v in picture.pixels[y, x])


def _rgb(hex_colour: str) -> np.ndarray:
    return np.array([int(hex_colour[i:i + 2], 16) for i in (1, 3, 5)])


def _matches(picture, colour: str) -> np.ndarray:
    """Which pixels of the plot box have the colour ``colour``."""
    left, top, right, bottom = picture.plot_box
    box = picture.pixels[top:bottom, left:right].astype(int)
    return np.abs(box - _rgb(colour)).sum(axis=2) <= 6


def _bar_height(picture, colour: str, x: int) -> int:
    """The longest run of ``colour`` down column ``x`` of the plot box (the legend's patch is a short one)."""
    longest = run = 0
    for match in _matches(picture, colour)[:, x]:
        run = run + 1 if match else 0
        longest = max(longest, run)
    return longest


def test_a_grids_filled_cells_are_coloured_by_fitness_and_its_empty_cells_blank():
    picture = archive_picture(_grid([4, 5], {0: -100.0, 7: -900.0, 19: -500.0}), "round 3, 256 env steps")
    assert picture.tag == TAGS["grid"] == "archive/heatmap"
    assert picture.pixels.dtype == np.uint8 and picture.pixels.ndim == 3 and picture.pixels.shape[2] == 3
    filled = {(0, 0), (1, 2), (3, 4)}  # flat cells 0, 7 and 19 of a 4 x 5 grid
    colours = {}
    for row in range(4):
        for col in range(5):
            colours[(row, col)] = _cell_centre(picture, 4, 5, row, col)
            assert (colours[(row, col)] != WHITE) == ((row, col) in filled), (row, col, colours[(row, col)])
    assert len({colours[cell] for cell in filled}) == 3  # three fitness values, three colours


def test_a_one_dimensional_grid_is_one_row_and_a_listing_model_draws_as_its_json():
    listing = EliteListing(kind="grid", dims=[40], elites=[EliteInfo(id="a", fitness=-3.0, cell=5),
                                                           EliteInfo(id="b", fitness=-1.0, cell=31)])
    assert grid_values(listing).shape == (1, 40)
    picture = archive_picture(listing)
    for col in range(40):
        assert (_cell_centre(picture, 1, 40, 0, col) != WHITE) == (col in (5, 31)), col
    again = archive_picture(json.loads(listing.model_dump_json()))
    assert np.array_equal(picture.pixels, again.pixels)
    # more than two dims fold into dims[0] rows
    assert grid_values(_grid([2, 3, 4], {23: 1.0})).shape == (2, 12)


def test_a_priority_archive_is_a_bar_per_elite_fittest_first_coloured_by_origin():
    listing = {"kind": "priority", "dims": None, "elites": [
        {"id": "a", "fitness": 10.0, "origin": "reward"}, {"id": "b", "fitness": 30.0, "origin": "diversity"},
        {"id": "c", "fitness": 20.0, "origin": "reward"}]}
    picture = archive_picture(listing)
    assert picture.tag == TAGS["priority"] == "archive/fitness"
    left, _, right, _ = picture.plot_box
    centres = [int((i + 0.5) * (right - left) / 3) for i in range(3)]  # x limits: one slot per bar
    reward, diversity = ORIGIN_COLOURS["reward"], ORIGIN_COLOURS["diversity"]
    heights = [_bar_height(picture, diversity, centres[0]), _bar_height(picture, reward, centres[1]),
               _bar_height(picture, reward, centres[2])]  # 30 (diversity), then 20 and 10
    assert heights[0] > heights[1] > heights[2] > 0, heights
    assert heights[0] / heights[2] == pytest.approx(3.0, rel=0.05)
    assert _bar_height(picture, reward, centres[0]) == 0  # the fittest is the diversity phase's

def test_an_empty_archive_draws_without_bars_or_cells():
    grid = archive_picture(_grid([3, 3], {}))
    assert all(_cell_centre(grid, 3, 3, r, c) == WHITE for r in range(3) for c in range(3))
    bars = archive_picture({"kind": "priority", "dims": None, "elites": []})
    for colour in ORIGIN_COLOURS.values():
        assert not _matches(bars, colour).any()


def test_png_bytes_decode_to_the_same_pixels():
    picture = archive_picture(_grid([2, 2], {1: 0.5}))
    decoded = np.asarray(Image.open(io.BytesIO(png_bytes(picture.pixels))).convert("RGB"))
    assert np.array_equal(decoded, picture.pixels)


# ---------------------------------------------------------------- runs


def _events(run_dir: Path) -> EventAccumulator:
    events = EventAccumulator(str(run_dir / "tb"), size_guidance={"images": 0, "scalars": 0})
    events.Reload()
    return events


def _final_listing(run_dir: Path) -> dict:
    """The run's archive from its files, listed as the archive service lists it."""
    config = load_config(run_dir / "config.yaml")
    book = SimpleNamespace(config=config.archive, archive=ArchiveBook.read(config.archive, run_dir / "archive"))
    return ArchiveBook.listing(book).model_dump()


def _check_images(run_dir: Path, summary) -> None:
    """Images under the grid's tag, each at env steps the archive scalars also use; the last one is
    archive-live.png and shows the archive as the run left it."""
    events = _events(run_dir)
    assert TAGS["grid"] in events.Tags()["images"], events.Tags()
    images = events.Images(TAGS["grid"])
    # the archive scalars are keyed by the slowest learner's env steps, as metrics.csv logs them
    metric_steps = [int(r["min_learner_steps"]) for r in read_rows(run_dir / "metrics.csv")]
    assert [e.step for e in events.Scalars("archive/num_elites")] == metric_steps
    final_steps = min(summary.learner_env_steps)
    assert images and all(e.step in {*metric_steps, final_steps} for e in images), [e.step for e in images]
    assert images[-1].step == final_steps
    live = (run_dir / LIVE_PNG).read_bytes()
    assert images[-1].encoded_image_string == live
    expected = archive_picture(_final_listing(run_dir), heading(summary.rounds, final_steps))
    assert np.array_equal(np.asarray(Image.open(io.BytesIO(live)).convert("RGB")), expected.pixels)
    assert (images[-1].height, images[-1].width) == expected.pixels.shape[:2]


def test_a_serial_run_writes_the_archive_image_to_tensorboard_and_archive_live_png(tmp_path, monkeypatch):
    monkeypatch.setattr(live_archive, "COST_FACTOR", 0.0)  # no waiting between pictures: one every round
    summary = pdo.run(SMOKE, mode="serial", run_dir=tmp_path, overrides=[
        "logging.tensorboard=true", "budget.env_steps_per_learner=384", "exploitation.start_steps=128"])
    assert summary.stats.num_elites > 0
    _check_images(tmp_path, summary)
    rounds = [int(r["env_steps"]) for r in read_rows(tmp_path / "rounds.csv")]
    assert rounds == [0, 128, 256]  # and the end, at the budget: the archive as the run left it
    assert [e.step for e in _events(tmp_path).Images(TAGS["grid"])] == [*rounds, 384]


class _NoTensorBoard:
    def image(self, *args) -> None:
        pass


def test_the_next_picture_waits_for_ten_times_the_last_ones_cost_and_a_failure_costs_no_run(tmp_path, monkeypatch):
    live = live_archive.LiveArchive(tmp_path, _NoTensorBoard())
    listing = _grid([2, 2], {0: 1.0})
    live.update(1, 0, lambda: listing)
    assert live.info.round == 1 and live.seconds > 0 and (tmp_path / LIVE_PNG).exists()
    live.update(2, 10, lambda: listing)  # within 10 x its cost of the first
    assert live.info.round == 1
    monkeypatch.setattr(live_archive, "COST_FACTOR", 0.0)
    live.update(2, 10, lambda: listing)
    assert (live.info.round, live.info.env_steps) == (2, 10)

    def no_listing():
        raise TransportError("the archive is away")

    live.update(3, 20, no_listing)  # logged, tried again later
    assert live.info.round == 2
    blocked = live_archive.LiveArchive(tmp_path / "blocked", _NoTensorBoard())
    blocked.path.mkdir(parents=True)  # its PNG's path is a folder: nothing can replace it
    blocked.update(1, 0, lambda: listing)
    assert blocked.info is None


def _until(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.5)
    return False


@pytest.mark.slow
@pytest.mark.long  # 24 s of a served run; the serial test above covers the image path in the default suite
def test_a_served_run_draws_its_archive_live_and_pdo_status_names_the_image(tmp_path, free_port, capsys):
    endpoint, result = f"tcp/127.0.0.1:{free_port}", {}
    thread = threading.Thread(target=lambda: result.update(summary=pdo.run(
        SMOKE, mode="processes", run_dir=tmp_path, console=Console(file=io.StringIO()),
        overrides=["logging.tensorboard=true", "budget.env_steps_per_learner=768", f"zenoh.listen=[{endpoint}]"])))
    thread.start()
    lines: list[str] = []

    def status_names_the_image() -> bool:
        try:
            cli.main(["status", "--connect", endpoint, "--run-dir", str(tmp_path)])
        except SystemExit:  # not up yet, or already gone
            return False
        lines[:] = [line for line in capsys.readouterr().out.splitlines() if line.startswith("archive image:")]
        return bool(lines)

    try:
        assert _until(status_names_the_image, 180.0)
    finally:
        thread.join(300)
    assert not thread.is_alive()
    prefix = f"archive image: {tmp_path}/{LIVE_PNG} (round "
    assert len(lines) == 1 and lines[0].startswith(prefix) and lines[0].endswith(")"), lines
    assert int(lines[0][len(prefix):-1]) >= 1
    _check_images(tmp_path, result["summary"])
