"""The report's archive pictures: one seed's archives per method on one colour scale, and, for
the dogfight, agents of four distant cells flown for one episode each (3-D picture, Tacview)."""

from __future__ import annotations

import numpy as np

from pdo.records.run_dir import ExperimentDir

from .folder import Context, RunInfo, image_link
from .tables import farthest_cells, fmt, grid_image, markdown_table, shared_limits


def archive_seed(ctx: Context, task: str, wanted: int | None) -> int | None:
    """The seed whose archives are drawn: ``wanted``, else the smallest every method finished."""
    finished = {e: {i.run.seed for i in ctx.task_infos(task) if i.run.method == e and i.finished}
                for e in ctx.entries}
    if wanted is not None:
        return wanted
    common = set.intersection(*finished.values()) if finished else set()
    if common:
        return min(common)
    anyone = set.union(*finished.values()) if finished else set()
    return min(anyone) if anyone else None


def _archive(info: RunInfo):
    from pdo.api import load_run

    try:
        return load_run(info.directory).archive
    except (FileNotFoundError, ValueError, OSError) as exc:
        return exc


def archives_section(ctx: Context, task: str, seed: int | None) -> str:
    from .figures import archives_figure

    out = [f"## The archives: {task}, seed {seed}", ""]
    if seed is None:
        return "\n".join([*out, "No finished run to draw.", ""])
    images, titles, skipped, dims_seen = [], [], [], set()
    for e in ctx.entries:
        info = next((i for i in ctx.task_infos(task) if i.run.method == e and i.run.seed == seed), None)
        if info is None or not info.finished:
            skipped.append(f"{e}: no finished run of seed {seed}")
            continue
        archive = _archive(info)
        if isinstance(archive, Exception) or archive is None:
            skipped.append(f"{e}: its archive does not read ({archive})")
            continue
        if archive.kind != "grid":
            skipped.append(f"{e}: a {archive.kind} archive (no grid to draw)")
            continue
        image = grid_image(archive.dims, [(el.cell, el.fitness) for el in archive])
        if image is None:
            skipped.append(f"{e}: a {len(archive.dims)}-D grid (only 1-D and 2-D grids are drawn)")
            continue
        dims_seen.add(tuple(archive.dims))
        images.append(image)
        titles.append(f"{ctx.label(e)}: {int(np.isfinite(image).sum())} of {image.size} cells")
    if images:
        limits = shared_limits(images)
        descriptor = next((i.config.env.descriptor for i in ctx.task_infos(task) if i.config is not None), None)
        two_d = any(len(d) == 2 for d in dims_seen)
        dogfight = descriptor == "dogfight_elevator_roll"
        xlabel = ("roll bin" if dogfight else "descriptor 2 bin") if two_d else "descriptor bin"
        ylabel = ("elevator bin" if dogfight else "descriptor 1 bin") if two_d else ""
        path = archives_figure(images, titles, limits, ctx.figures / f"archives-{task}.png", xlabel, ylabel)
        out += [image_link(ctx, path, "archives"), "",
                f"One colour scale for all: fitness {fmt(limits[0])} to {fmt(limits[1])}; empty cells blank"
                + ("; rows: descriptor 1 increasing downwards, columns: descriptor 2 increasing to the right"
                   if two_d else "") + (f" (descriptor {descriptor})" if descriptor else "") + ".", ""]
    if skipped:
        out += ["Not drawn: " + "; ".join(skipped) + ".", ""]
    return "\n".join(out)


# ---------------------------------------------------------------------- trajectories (the dogfight)


def fly(config, state: dict, seed: int | None = None):
    """One deterministic evaluation episode of a learner state, recorded: (recording, its return).
    The agent is rebuilt and flown by ``pdo evaluate``'s own code (pdo.cli.evaluate)."""
    import gymnasium as gym

    from pdo.cli.evaluate import evaluate_state

    env = config.env.model_copy(update={"eval_kwargs": config.env.eval_kwargs | {"record": True}})
    config = config.model_copy(update={"env": env})
    recordings = []

    class Keep(gym.Wrapper):
        def step(self, action):
            out = self.env.step(action)
            if out[2] or out[3]:
                recordings.append(self.env.unwrapped.recording)
            return out

    evaluation = evaluate_state(config, state, episodes=1, seed=seed, wrap=Keep)
    return recordings[-1], float(evaluation.returns[0])


def trajectories_section(ctx: Context, task: str, seed: int | None, entry: str | None, cells: int) -> str:
    from pdo.envs.dogfight.recording import plot_trajectories, to_acmi

    from .figures import compose

    out = [f"## Trajectories: {task}", ""]
    canonical = ctx.canonical()
    entry = entry or next((e for e in ctx.entries if canonical.get(e) == "pdo"), ctx.entries[0])
    info = next((i for i in ctx.task_infos(task) if i.run.method == entry and i.run.seed == seed), None)
    if info is None or not info.finished or info.config is None:
        return "\n".join([*out, f"Not drawn: no finished run of {entry}, seed {seed}.", ""])
    archive = _archive(info)
    if isinstance(archive, Exception) or archive is None or archive.kind != "grid" or len(archive) == 0:
        return "\n".join([*out, f"Not drawn: {info.run.name} has no grid archive with elites.", ""])
    elites = list(archive)
    coords = np.array([np.unravel_index(el.cell, archive.dims) for el in elites])
    chosen = [elites[k] for k in farthest_cells(coords, [el.fitness for el in elites], cells)]
    seed_eval = info.config.seed_for("eval")
    folder = ExperimentDir(ctx.out).trajectories
    folder.mkdir(exist_ok=True)
    pictures, rows = [], []
    for elite in chosen:
        cell = tuple(int(c) for c in np.unravel_index(elite.cell, archive.dims))
        tag = "-".join(map(str, cell))
        try:
            recording, episode_return = fly(info.config, elite.agent["state"], seed_eval)
        except (Exception, SystemExit) as exc:  # an agent that does not load or fly: the rest of the report stands
            return "\n".join([*out, f"Not drawn: elite {elite.id} of {info.run.name} does not fly ({exc}).", ""])
        acmi = to_acmi(recording, folder / f"{info.run.name}-cell-{tag}.acmi")
        red_locks = int(np.sum(recording.red_locks))
        title = f"cell {cell}: fitness {elite.fitness:.1f}, this episode {episode_return:.1f}"
        picture = plot_trajectories(recording, ctx.figures / f"trajectory-{info.run.name}-cell-{tag}.png", title)
        pictures.append(picture)
        rows.append([str(cell), elite.id, fmt(elite.fitness, 3), fmt(episode_return, 3), str(len(recording.steps) - 1),
                     str(red_locks), f"[{ctx.rel(acmi)}]({ctx.rel(acmi)})"])
    combined = compose(pictures, ctx.figures / f"trajectories-{task}.png")
    out += [f"{len(chosen)} agents of {info.run.name}'s archive from distant cells (farthest-point sampling over "
            "the cells' grid coordinates, from the fittest elite), each flown for one deterministic episode from the "
            f"run's evaluation seed {seed_eval} (the same start for all, as in the paper's figure). Red: the agent; "
            "blue: the scripted expert.", "", image_link(ctx, combined, "trajectories"), "",
            markdown_table(["cell", "elite", "fitness (archive)", "this episode's return", "decision steps",
                            "red lock steps", "Tacview"], rows, [False, False, True, True, True, True, False]), ""]
    return "\n".join(out)
