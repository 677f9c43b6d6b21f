"""``pdo evaluate``: replay a saved agent (a checkpoint, an exported elite, or a run's elite) and
print its return, length and descriptor; optionally film it (MuJoCo, ``--video``) or record it
for Tacview (the dogfight, ``--acmi``).

    pdo evaluate RUN_DIR/checkpoints/best.safetensors
    pdo evaluate archive-export/l0-1024.safetensors --episodes 20 --seed 7
    pdo evaluate RUN_DIR --elite best|ID|CELL --video best.mp4

The agent is rebuilt and evaluated by the code the learners and the diversifier use
(``policy_from_state``, ``evaluate_policy``) with the run's config: the one embedded in the file,
else the ``config.yaml`` of the run directory around it. With the default episodes and seed (the
run's evaluation episodes) the mean return is the fitness the archive stored.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from pdo.agent.safetensors_io import AgentFileError, load_agent
from pdo.records.run_dir import RunDir

EPILOG = """\
PATH is an agent file (a learner checkpoint, *.safetensors, or an older *.pdoc; an exported elite)
or a run directory, whose archive's elite --elite picks: best (the default), an elite id, or a grid
cell (3,5 or its flat index as elites.json shows it). The defaults of --episodes and --seed are the
run's own evaluation episodes, so the mean return reproduces the archive's fitness.

--video needs an OpenGL backend for MuJoCo's offscreen renderer: MUJOCO_GL=egl (GPU or Mesa EGL,
the default here when no display is set) or MUJOCO_GL=osmesa (software)."""


@dataclass
class Target:
    """What to evaluate: a learner state, the run config that built it, what the file says of it."""

    label: str
    state: dict[str, np.ndarray]
    config: Any  # RunConfig
    config_source: str
    stored: dict[str, Any] = field(default_factory=dict)  # id, fitness, descriptor, ... as stored


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from .args import SET_HELP, override

    parser.epilog = EPILOG
    parser.add_argument("path", type=Path, metavar="PATH", help="an agent file, or a run directory (with --elite)")
    parser.add_argument("--elite", metavar="WHICH", help="in a run directory: best (default), an elite id, or a cell")
    parser.add_argument("--episodes", type=int, metavar="N", help="episodes (default: the run's env.eval_episodes)")
    parser.add_argument("--seed", type=int, help="seed of the first episode, then +1 each (default: the run's "
                        "evaluation seed)")
    parser.add_argument("--config", type=Path, metavar="FILE",
                        help="the run config, for a file that embeds none and lies outside its run directory")
    parser.add_argument("--trust-config", action="store_true",
                        help="let the config embedded in an agent file import the modules it names (env.packages, "
                             "module:function); a file from elsewhere is refused that without this")
    parser.add_argument("--set", dest="overrides", action="append", default=[], type=override, metavar="KEY=VALUE",
                        help=SET_HELP + "; e.g. --set env.eval_kwargs.max_steps=100 (changes the fitness)")
    parser.add_argument("--video", type=Path, metavar="OUT.mp4", help="film the episodes (MuJoCo tasks)")
    parser.add_argument("--acmi", type=Path, metavar="OUT.acmi",
                        help="record the episodes for Tacview (the dogfight); episode k > 1 goes to OUT-k.acmi")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


# ---------------------------------------------------------------------- what to evaluate


def _config(text_or_path: str | Path, overrides: list[str]):
    from pdo.api import resolve_config

    source = text_or_path if isinstance(text_or_path, Path) else yaml.safe_load(text_or_path)
    return resolve_config(source, overrides)


def _run_config_near(path: Path) -> Path | None:
    """The config.yaml of the run directory a file lies in (checkpoints/, learners/<i>/)."""
    for directory in list(path.resolve().parents)[:3]:
        if RunDir(directory).is_run():
            return RunDir(directory).config
    return None


def parse_cell(text: str, dims: tuple[int, ...]) -> int | None:
    """``"3,5"`` (one index per grid dimension) or a flat index -> the flat cell index; None if neither."""
    parts = text.split(",")
    if not all(p.strip().lstrip("-").isdigit() for p in parts):
        return None
    index = [int(p) for p in parts]
    if len(index) == 1:
        return index[0] if 0 <= index[0] < int(np.prod(dims)) else None
    if len(index) != len(dims) or not all(0 <= i < d for i, d in zip(index, dims, strict=True)):
        return None
    return int(np.ravel_multi_index(index, dims))


def choose_elite(archive, which: str):
    """The archive's ``best`` elite, the one with id ``which``, or the one in grid cell ``which``."""
    if len(archive) == 0:
        raise SystemExit("pdo evaluate: the run's archive is empty")
    if which == "best":
        return archive.top(1)[0]
    if which in archive:
        return archive.get(which)
    cell = parse_cell(which, archive.dims) if archive.kind == "grid" else None
    if cell is None:
        raise SystemExit(f"pdo evaluate: no elite {which!r}: give best, an elite id"
                         + (f" or a cell of the {'x'.join(map(str, archive.dims))} grid" if archive.kind == "grid"
                            else ""))
    elite = archive.elite_in_cell(cell)
    if elite is None:
        raise SystemExit(f"pdo evaluate: grid cell {which} (flat {cell}) is empty")
    return elite


def _from_run_dir(run_dir: Path, which: str, overrides: list[str]) -> Target:
    from pdo.api import load_run
    from pdo.archive_service.book import elite_info

    try:
        record = load_run(run_dir)
    except FileNotFoundError as exc:
        raise SystemExit(f"pdo evaluate: {exc}") from None
    if record.archive is None:
        raise SystemExit(f"pdo evaluate: {run_dir} holds no archive; give one of its checkpoints instead")
    elite = choose_elite(record.archive, which)
    config = _config(RunDir(run_dir).config, overrides) if overrides else record.config
    return Target(f"{run_dir} elite {elite.id}", elite.agent["state"], config, str(RunDir(run_dir).config),
                  elite_info(elite).model_dump(mode="json"))


def resolve_target(path: Path, elite: str | None = None, config_file: Path | None = None,
                   overrides: list[str] | None = None, trust: bool = False) -> Target:
    overrides = list(overrides or [])
    if path.is_dir():
        return _from_run_dir(path, elite or "best", overrides)
    if elite is not None:
        raise SystemExit(f"pdo evaluate: --elite picks an elite of a run directory; {path} is a file")
    try:
        agent = load_agent(path)
    except AgentFileError as exc:
        raise SystemExit(f"pdo evaluate: {exc}") from None
    if config_file is not None:
        config, source = _config(config_file, overrides), str(config_file)
    elif agent.config_yaml is not None:
        config, source = _config(agent.config_yaml, overrides), "embedded in the file"
        _refuse_imports(config, path, trust)
    elif (near := _run_config_near(path)) is not None:
        config, source = _config(near, overrides), str(near)
    else:
        raise SystemExit(f"pdo evaluate: {path} embeds no run config and lies in no run directory: pass --config")
    return Target(f"{path} ({agent.kind})", agent.state, config, source, agent.info)


def _refuse_imports(config, path: Path, trust: bool) -> None:
    """A file's own config may name modules to import (env.packages, module:function descriptors,
    module:Env ids): code runs only where the user says so, with --config or --trust-config."""
    env = config.env
    imports = [*env.packages, *([env.descriptor] if env.descriptor and ":" in env.descriptor else []),
               *([env.id] if ":" in env.id else [])]
    if imports and not trust:
        raise SystemExit(f"pdo evaluate: the config embedded in {path} imports {', '.join(imports)}; "
                         "pass --trust-config to run that code, or --config FILE to use a config of your own")


# ---------------------------------------------------------------------- evaluation and recorders


def _spaces(config):
    """The env's spaces and its unwrapped class, as the diversifier probes them."""
    import gymnasium as gym

    import pdo.envs  # noqa: F401  (registers the dogfight)

    env = gym.make(config.env.id, **config.env.kwargs)
    try:
        return env.observation_space, env.action_space, env.unwrapped
    finally:
        env.close()


def evaluate_state(config, state: dict[str, np.ndarray], episodes: int | None = None, seed: int | None = None,
                   wrap=None):
    """Evaluate a learner state as the learners do: ``episodes`` (default the run's) deterministic
    episodes from ``seed`` (default the run's evaluation seed), observation statistics frozen."""
    import torch

    from pdo.agent.evaluation import evaluate_policy
    from pdo.agent.layout import policy_part
    from pdo.agent.policy import policy_from_state
    from pdo.agent.schema import AgentSchema

    obs_space, action_space, _ = _spaces(config)
    try:
        AgentSchema.build(config, obs_space, action_space).check_state(policy_part(state), part="policy")
    except ValueError as exc:
        raise SystemExit(f"pdo evaluate: the agent does not fit the run's networks: {exc}") from None
    policy, normalizer = policy_from_state(config, state, obs_space, action_space)
    threads = torch.get_num_threads()
    torch.set_num_threads(config.learner.torch_threads)  # as the learners evaluate
    try:
        return evaluate_policy(config, policy, normalizer, episodes,
                               config.seed_for("eval") if seed is None else seed, wrap=wrap)
    finally:
        torch.set_num_threads(threads)


def _with_eval_kwargs(config, **kwargs):
    env = config.env.model_copy(update={"eval_kwargs": config.env.eval_kwargs | kwargs})
    return config.model_copy(update={"env": env})


NO_GL = ("MuJoCo's offscreen renderer needs an OpenGL backend: set MUJOCO_GL=egl (GPU or Mesa EGL) or "
         "MUJOCO_GL=osmesa (software)")


def _check_rendering(config) -> None:
    """One frame before the episodes, so that a missing GL backend is one line, not a traceback."""
    import gymnasium as gym

    import pdo.envs  # noqa: F401

    if "MUJOCO_GL" not in os.environ and sys.platform.startswith("linux") and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        os.environ["MUJOCO_GL"] = "egl"  # headless: MuJoCo's default backend (GLFW) needs a display
    gym.spec(config.env.id)  # an unknown id is its own error, not a GL one
    kwargs = config.env.kwargs | config.env.eval_kwargs
    try:
        env = gym.make(config.env.id, **config.env.kwargs)  # imports MuJoCo, which loads its GL backend
        modes = env.metadata.get("render_modes") or []
        env.close()
        if "rgb_array" not in modes:
            raise SystemExit(f"pdo evaluate: {config.env.id} draws no frames; --video is for MuJoCo tasks "
                             "(the dogfight records with --acmi)")
        env = gym.make(config.env.id, **kwargs, render_mode="rgb_array")
        try:
            env.reset(seed=0)
            frame = env.render()
        finally:
            env.close()
    except Exception as exc:
        mujoco = "mujoco" in str(gym.spec(config.env.id).entry_point).lower() or "mujoco" in sys.modules
        hint = f"; {NO_GL} (MUJOCO_GL is {os.environ.get('MUJOCO_GL')!r})" if mujoco else ""
        raise SystemExit(f"pdo evaluate: cannot render {config.env.id} ({type(exc).__name__}: {exc}){hint}") from None
    if not isinstance(frame, np.ndarray) or frame.ndim != 3:
        raise SystemExit(f"pdo evaluate: {config.env.id} renders no RGB frames")


def _recorders(config, video: Path | None, acmi: Path | None):
    """The config to evaluate with, the env wrapper that records, and the recorders."""
    import gymnasium as gym

    recorders: list = []
    if video is not None:
        _check_rendering(config)
        config = _with_eval_kwargs(config, render_mode="rgb_array")
    if acmi is not None:
        *_, unwrapped = _spaces(config)
        if not hasattr(unwrapped, "recording"):
            raise SystemExit(f"pdo evaluate: --acmi records dogfight episodes; {config.env.id} is not the dogfight")
        config = _with_eval_kwargs(config, record=True)

    class Recorder(gym.Wrapper):
        """Watches the evaluation episodes: frames to the video, each dogfight episode's recording kept."""

        def __init__(self, env) -> None:
            super().__init__(env)
            self.writer, self.frames, self.recordings = None, 0, []
            if video is not None:
                import imageio.v2 as imageio

                fps = env.metadata.get("render_fps") or 30
                self.writer = imageio.get_writer(str(video), fps=fps)
            recorders.append(self)

        def _film(self) -> None:
            if self.writer is not None:
                self.writer.append_data(self.env.render())
                self.frames += 1

        def reset(self, **kwargs):
            out = self.env.reset(**kwargs)
            self._film()
            return out

        def step(self, action):
            out = self.env.step(action)
            self._film()
            if acmi is not None and (out[2] or out[3]):  # the env makes a fresh recording at each reset
                self.recordings.append(self.env.unwrapped.recording)
            return out

        def close(self) -> None:
            if self.writer is not None:
                self.writer.close()
            super().close()

    wrap = Recorder if (video is not None or acmi is not None) else None
    return config, wrap, recorders


def _write_acmi(recordings: list, path: Path) -> list[str]:
    from pdo.envs.dogfight.recording import to_acmi

    paths = []
    for k, recording in enumerate(recordings, start=1):
        out = path if k == 1 else path.with_name(f"{path.stem}-{k}{path.suffix}")
        paths.append(str(to_acmi(recording, out)))
    return paths


# ---------------------------------------------------------------------- the command


def command(args: argparse.Namespace) -> int:
    from pdo.config.user_packages import TaskError, load_user_packages

    if args.episodes is not None and args.episodes < 1:
        raise SystemExit("pdo evaluate: --episodes must be at least 1")
    target = resolve_target(args.path, args.elite, args.config, args.overrides, args.trust_config)
    try:
        load_user_packages(target.config.env)  # the run's own env and descriptor, registered as in its workers
    except TaskError as exc:
        raise SystemExit(f"pdo evaluate: {exc}") from None
    config, wrap, recorders = _recorders(target.config, args.video, args.acmi)
    evaluation = evaluate_state(config, target.state, args.episodes, args.seed, wrap=wrap)
    episodes = len(evaluation.returns)
    seed = config.seed_for("eval") if args.seed is None else args.seed
    result = {
        "agent": target.label, "config": target.config_source, "episodes": episodes, "seed": seed,
        "fitness": evaluation.fitness, "returns": evaluation.returns, "lengths": evaluation.lengths,
        "descriptor": None if evaluation.descriptor is None else [float(d) for d in evaluation.descriptor],
        "endings": evaluation.endings, "stored": target.stored,
    }
    if args.video is not None:
        result |= {"video": str(args.video), "video_frames": sum(r.frames for r in recorders)}
    if args.acmi is not None:
        result["acmi"] = _write_acmi([x for r in recorders for x in r.recordings], args.acmi)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        _print(result)
    return 0


def _print(result: dict) -> None:
    print(result["agent"])
    plural = "s" if result["episodes"] != 1 else ""
    print(f"  config: {result['config']}; {result['episodes']} episode{plural} from seed {result['seed']}")
    endings = result["endings"] if len(result["endings"]) == result["episodes"] else [""] * result["episodes"]
    print(f"  {'episode':>7}  {'return':>12}  {'length':>7}  ending")
    for k, (ret, length, ending) in enumerate(zip(result["returns"], result["lengths"], endings, strict=True), 1):
        print(f"  {k:>7}  {ret:>12.3f}  {length:>7}  {ending}")
    values = result["descriptor"]
    descriptor = "-" if values is None else "[" + ", ".join(f"{d:.4f}" for d in values) + "]"
    print(f"  mean return {result['fitness']:.4f} (std {np.std(result['returns']):.4f}), "
          f"mean length {np.mean(result['lengths']):.1f}, descriptor {descriptor}")
    stored = result["stored"].get("fitness")
    if stored is not None:
        print(f"  stored fitness {stored:.4f} (difference {result['fitness'] - stored:+.3g})")
    if "video" in result:
        print(f"  video: {result['video']} ({result['video_frames']} frames)")
    for path in result.get("acmi", []):
        print(f"  Tacview: {path}")
