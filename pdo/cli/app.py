"""The ``pdo`` command: every entry point of the project as one argparse app with subcommands.

    pdo run [CONFIG] [--set KEY=VALUE ...]     the experiment (coordinator, router, every role)
    pdo worker --connect tcp/HOST:7447 --role learner
    pdo status --connect tcp/127.0.0.1:7447    live actors, like `ray list actors`
    pdo archive stats|elites|export --connect ...   (or --run-dir RUN_DIR alone: a finished run, offline)
    pdo evaluate PATH [--elite best|ID|CELL]   replay a saved agent (checkpoint, exported elite, run's elite)
    pdo train CONFIG / pdo demo / pdo dogfight-replay
    pdo config show [CONFIG] [--set ...]       the resolved config, every field described

``pdo evaluate``, ``pdo train``, ``pdo demo`` and ``pdo dogfight-replay`` keep their parsers and
actions beside their code (``add_arguments(parser)`` and ``command(args) -> int`` in
``pdo.cli.evaluate``, ``pdo.cli.train``, ``pdo.cli.demo`` and
``pdo.envs.dogfight.replay``); those modules are imported only
when their subcommand is chosen, so ``pdo status`` starts without torch. The config file and
``--set`` are parsed by :mod:`pdo.cli.args` for every subcommand. The old script names
(``pdo-coordinator``, ``pdo-worker``, ``pdo-train``, ``pdo-demo``, ``pdo-dogfight-replay``) are
aliases: the same app with the subcommand prepended.
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import signal
import socket
import sys
import textwrap
import threading
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import zenoh

from pdo import __version__
from pdo.config import ZenohConfig
from pdo.config.loader import ConfigError
from pdo.records.run_dir import CONFIG, RunDir
from pdo.records.run_lock import RunDirLocked
from pdo.wire import access, protocol
from pdo.wire.keys import ANY_RUN_STATUS, RunKeys
from pdo.wire.protocol import EliteBatchReply
from pdo.wire.transport import RouterStartError, TransportError, open_client, request, request_json

from .args import add_config_arguments, commented_yaml, config_from_args, config_sections

USAGE_ERROR = 2  # exit status of an error in what the user gave or asked for (argparse's own)
FORMATTER = argparse.RawDescriptionHelpFormatter


# ---------------------------------------------------------------------- clients of a running run


def _session(connect: list[str], zenoh_config: Path | None = None, credentials: Path | None = None,
             as_user: str = "viewer") -> zenoh.Session:
    """A client of the router; with a run's credentials file, logged in as its read-only viewer (or
    ``as_user``: ``pdo worker``'s joiner)."""
    login = access.load_login(credentials, as_user) if credentials is not None else None
    try:
        return open_client(ZenohConfig(connect=connect, config_file=zenoh_config), connect, login)
    except zenoh.ZError:  # zenoh's words ("Unable to connect ... orchestrator.rs:447") name neither cause
        raise TransportError(_why_no_session(connect, credentials)) from None


def _why_no_session(connect: list[str], credentials: Path | None) -> str:
    """No session: nothing listens at the endpoints, or a router does and refused this login."""
    listening = [endpoint for endpoint in connect if _tcp_listens(endpoint)]
    if not listening:
        return (f"no router listens at {', '.join(connect)}: is the run up? (`pdo run` starts its router; "
                f"check the host and port)")
    if credentials is None:
        return (f"the router at {listening[0]} refused a session without credentials: the run has an ACL; "
                f"pass --run-dir RUN_DIR (its access/credentials.json) or --credentials FILE")
    return f"the router at {listening[0]} refused the login in {credentials}: is it this run's file?"


def _tcp_listens(endpoint: str) -> bool:
    """Whether a TCP listener answers at a ``tcp/HOST:PORT`` endpoint (other transports: assumed so)."""
    if not endpoint.startswith("tcp/"):
        return True
    host, _, port = endpoint[4:].rpartition(":")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=2.0):
            return True
    except (OSError, ValueError):
        return False


def _credentials(args: argparse.Namespace) -> Path | None:
    """--credentials, else the run directory's own file (none where the run has no generated ACL)."""
    if args.credentials is not None or args.run_dir is None:
        return args.credentials
    if not RunDir(args.run_dir).is_run():
        raise SystemExit(f"pdo {args.command}: {args.run_dir} is not a run directory (no {CONFIG}): pass the "
                         "folder `pdo run` wrote (its --run-dir), or --credentials FILE")
    path = RunDir(args.run_dir).credentials
    return path if path.exists() else None


def answering_runs(session: zenoh.Session, timeout: float = 5.0) -> list[str]:
    """The run ids of the coordinators that answer on this router, in the order they answered."""
    runs = [RunKeys.run_id_of(str(reply.ok.key_expr)) for reply in session.get(ANY_RUN_STATUS, timeout=timeout)
            if reply.ok is not None]
    return list(dict.fromkeys(runs))


def discover_run(session: zenoh.Session, timeout: float = 5.0) -> str:
    """The run id of the first coordinator that answers on this router."""
    runs = answering_runs(session, timeout)
    if not runs:
        raise TransportError("no PDO coordinator answered on this router")
    return runs[0]


def _keys(session: zenoh.Session, run_id: str | None) -> RunKeys:
    """The named run's keys; without a name, the first run whose coordinator answers."""
    return RunKeys(run_id or discover_run(session))


def _unknown_run(session: zenoh.Session, run_id: str | None, exc: TransportError) -> TransportError:
    """A named run's coordinator did not answer: say which runs do, where others do."""
    runs = answering_runs(session) if run_id is not None else []
    if not runs or run_id in runs:
        return exc
    return TransportError(f"no run {run_id!r} answers on this router (runs that answer: {', '.join(runs)}); "
                          "pass one of them to --run-id, or no --run-id for the first")


def _add_connection_arguments(parser: argparse.ArgumentParser, offline: bool = False) -> None:
    """``offline``: --connect is optional, and --run-dir alone reads the run's files instead."""
    parser.add_argument("--connect", action="append", required=not offline, metavar="ENDPOINT",
                        help="router endpoint, e.g. tcp/127.0.0.1:7447 (repeatable)"
                        + ("; without it, --run-dir is read offline" if offline else ""))
    parser.add_argument("--run-id", help="the run to read (default: the first run that answers on the router)")
    parser.add_argument("--zenoh-config", type=Path, metavar="FILE", help="a Zenoh JSON5 file (TLS)")
    run_dir_help = ("the run's directory: log in as its viewer (DIR/access/credentials.json), as a run with the "
                    "generated access control requires")
    if offline:
        run_dir_help = ("alone: read this finished (or stopped) run's archive from its files; with --connect: "
                        + run_dir_help.removeprefix("the run's directory: "))
    parser.add_argument("--run-dir", type=Path, metavar="DIR", help=run_dir_help)
    parser.add_argument("--credentials", type=Path, metavar="FILE",
                        help="a run's access/credentials.json, copied from its run directory (viewer login)")


def status(args: argparse.Namespace) -> int:
    session = _session(args.connect, args.zenoh_config, _credentials(args))
    try:
        keys = _keys(session, args.run_id)
        try:
            data = request_json(session, keys.coordinator_status)
        except TransportError as exc:
            raise _unknown_run(session, args.run_id, exc) from None
        if args.json:
            print(json.dumps(data, indent=2))
            return 0
        print(f"run {data['run_id']}: {data['elapsed_s']:.0f} s")
        header = ("role", "index", "host", "pid", "alive", "env steps", "fitness", "restarts", "heard")
        print("{:<12}{:>6}  {:<16}{:>8}{:>7}{:>11}{:>10}{:>10}{:>10}".format(*header))
        for actor in data["actors"]:
            fitness = "" if actor["fitness"] is None else f"{actor['fitness']:.1f}"
            heard = "" if actor.get("last_heard_s") is None else f"{actor['last_heard_s']:.0f} s ago"
            alive = ("STALLED" if actor.get("stalled") else "yes") if actor["alive"] else "no"
            print(f"{actor['role']:<12}{actor['index']:>6}  {actor['host']:<16}{actor['pid']:>8}"
                  f"{alive:>7}{actor['env_steps']:>11}{fitness:>10}{actor['restarts']:>10}{heard:>10}")
        _print_method_state(data)
        for actor in data["actors"]:
            if actor.get("disk_error"):  # a full disk: the learner trains on and holds its submissions
                print(f"warning: {actor['role']} {actor['index']}: {actor['disk_error']}; it trains on and retries")
        if data.get("misattributed"):
            print(f"dropped {data['misattributed']} per-learner message(s) whose body named another learner than "
                  "their key (docs/security.md)")
        if image := data.get("archive_image"):  # its path is relative to the run directory (--run-dir here)
            print(f"archive image: {args.run_dir or 'RUN_DIR'}/{image['path']} (round {image['round']})")
        return 0
    finally:
        session.close()


def _print_method_state(data: dict) -> None:
    """The DvD methods' bandit and lockstep, under the actors."""
    bandit, lockstep = data.get("bandit"), data.get("lockstep")
    if bandit:
        counts = (f"alpha {bandit['alpha']} beta {bandit['beta']}" if bandit["algorithm"] == "thompson"
                  else f"pulls {bandit['pulls']} rewards {bandit['rewards']}")
        print(f"bandit ({bandit['algorithm']}): lambda {bandit['weight']} (arm {bandit['arm']} of {bandit['arms']}), "
              f"{bandit['updates']} updates, {counts}")
    if lockstep:
        wait = lockstep["mean_step_wait_s"]
        print(f"lockstep: {lockstep['steps']} steps, last members {lockstep['last_answered']}, "
              f"mean step wait {'-' if wait is None else f'{wait * 1000:.1f} ms'}, {lockstep['rejected']} rejected")
        for actor in data["actors"]:
            if actor["role"] == "learner" and actor.get("lockstep_steps"):
                print(f"  learner {actor['index']}: {actor['lockstep_steps']} steps, {actor['lockstep_missed']} "
                      f"without the hub, {actor['lockstep_wait_s']:.1f} s waiting")


def archive(args: argparse.Namespace) -> int:
    """``pdo archive``: live with --connect, else offline from --run-dir; the same JSON either way."""
    if not args.connect:
        return archive_offline(args)
    session = _session(args.connect, args.zenoh_config, _credentials(args))
    try:
        keys = _keys(session, args.run_id)
        if args.what in ("stats", "elites"):
            key = keys.archive_stats if args.what == "stats" else keys.archive_elites
            print(json.dumps(request_json(session, key), indent=2))
            return 0
        listing = request_json(session, keys.archive_elites)
        config = _run_config(args.run_dir)  # the viewer's copy of the run directory may lack it

        def elites():
            for elite in listing["elites"]:
                reply = request(session, keys.archive_elite(elite["id"]), None, EliteBatchReply, timeout=30.0)
                for state in reply.elites:
                    yield state.info.model_dump(mode="json"), protocol.numpy_dict(state.state, copy=False)

        return _export(Path(args.out), listing, elites(), config)
    finally:
        session.close()


def _run_config(run_dir: Path | None):
    """The run's config.yaml (what an exported elite embeds), or None where there is none."""
    from pdo.config.loader import load_config

    path = None if run_dir is None else RunDir(run_dir).config
    return load_config(path) if path is not None and path.exists() else None


def archive_offline(args: argparse.Namespace) -> int:
    """A finished run's archive (snapshot plus journal, read only), answered as the live service answers."""
    from pdo.archive_service.book import ArchiveBook, elite_info

    name = f"pdo archive {args.what}"
    if args.run_dir is None:
        raise SystemExit(f"{name}: give --connect ENDPOINT (a running run) or --run-dir RUN_DIR (a run's "
                         "directory, read offline)")
    live_only = [f"--{o.replace('_', '-')}" for o in ("run_id", "zenoh_config", "credentials") if getattr(args, o)]
    if live_only:
        raise SystemExit(f"{name}: {', '.join(live_only)} only with --connect")
    config = _run_config(args.run_dir)
    if config is None:
        raise SystemExit(f"{name}: {args.run_dir} is not a run directory (no {CONFIG})")
    if not RunDir(args.run_dir).archive.is_dir():
        raise SystemExit(f"{name}: {args.run_dir} holds no archive (no archive/ folder)")
    try:
        archive = ArchiveBook.read(config.archive, RunDir(args.run_dir).archive)
    except ValueError as exc:  # a damaged snapshot
        raise SystemExit(f"{name}: {exc}") from None
    # the service's own reply builders (they read only .config and .archive), so the JSON is the live one
    book = SimpleNamespace(config=config.archive, archive=archive)
    if args.what in ("stats", "elites"):
        reply = ArchiveBook.stats(book) if args.what == "stats" else ArchiveBook.listing(book)
        print(json.dumps(json.loads(protocol.to_json(reply)), indent=2))
        return 0
    listing = json.loads(protocol.to_json(ArchiveBook.listing(book)))
    elites = ((elite_info(e).model_dump(mode="json"), e.agent["state"]) for e in archive)
    return _export(Path(args.out), listing, elites, config)


def _export(out: Path, listing: dict, elites: Iterable[tuple[dict, dict]], config) -> int:
    """elites.json, and one agent file per elite: ``<id>.safetensors`` with the run's config when known."""
    from pdo.agent.safetensors_io import save_agent

    out.mkdir(parents=True, exist_ok=True)
    (out / "elites.json").write_text(json.dumps(listing, indent=2))
    count = 0
    for info, state in elites:
        save_agent(out / f"{info['id']}.safetensors", state, "elite", config=config, info=info)
        count += 1
    print(f"exported {count} elites to {out}" + ("" if config is not None else
          " (no run config embedded: pass --run-dir RUN_DIR to embed it, or --config to pdo evaluate)"))
    return 0


def _client(action: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """A client subcommand: transport failures are one line, not a traceback."""

    def run(args: argparse.Namespace) -> int:
        try:
            return action(args)
        except (TransportError, zenoh.ZError) as exc:
            raise SystemExit(f"pdo {args.command}: {exc}{_login_hint(args, exc)}") from None

    return run


def _login_hint(args: argparse.Namespace, exc: Exception) -> str:
    """A run with an ACL lets an anonymous client connect but answers none of its queries: say so."""
    anonymous = getattr(args, "connect", None) and getattr(args, "credentials", None) is None \
        and getattr(args, "run_dir", None) is None
    told = ("refused a session", "no router listens", "runs that answer")  # errors that already say what to do
    if not anonymous or any(words in str(exc) for words in told):
        return ""
    return (" (a run with an ACL answers only logged-in clients: pass --run-dir RUN_DIR, for its "
            "access/credentials.json, or --credentials FILE)")


def _add_status(parser: argparse.ArgumentParser) -> None:
    _add_connection_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print the raw JSON")
    parser.set_defaults(func=_client(status))


ARCHIVE_COMMANDS = {"stats": "JSON: num_elites, coverage, qd_score (minus archive.qd_offset), qd_score_min (minus "
                              "the archive's lowest fitness), qd_score_raw, ...",
                    "elites": "JSON: every elite's metadata",
                    "export": "every elite's full state, one safetensors file each, and elites.json"}
ARCHIVE_EPILOG = """\
examples:
  pdo archive {what} --connect tcp/127.0.0.1:7447 --run-dir runs/hopper-pdo   a running run (viewer login)
  pdo archive {what} --run-dir runs/hopper-pdo                                a finished run, from its files"""


def _add_archive(parser: argparse.ArgumentParser) -> None:
    whats = parser.add_subparsers(dest="what", required=True, metavar="WHAT")
    for what, summary in ARCHIVE_COMMANDS.items():
        sub = whats.add_parser(what, help=summary, description=summary, formatter_class=FORMATTER,
                               epilog=ARCHIVE_EPILOG.format(what=what if what != "export" else "export OUT_DIR"))
        if what == "export":
            sub.add_argument("out", nargs="?", default="archive-export", metavar="OUT_DIR",
                             help="output folder (default: archive-export)")
        _add_connection_arguments(sub, offline=True)
        sub.add_argument("--json", action="store_true", help=argparse.SUPPRESS)  # accepted, as before
    parser.set_defaults(func=_client(archive))


# ---------------------------------------------------------------------- pdo run


RUN_EPILOG = """\
examples:
  pdo run                                        the embedded default (PDO on Hopper-v5, M = 2)
  pdo run configs/smoke/pdo-pendulum.yaml --set budget.env_steps_per_learner=4096
  pdo run CONFIG --no-local-learners             learners join from other hosts (pdo worker)
  pdo run CONFIG --mode serial                   one process, no router: reproducible

The run directory (logging.output_dir/run_id unless --run-dir) receives the resolved config,
the archive snapshots and journal, per-learner checkpoints, worker logs, metrics.csv,
rounds.csv, events.csv, TensorBoard scalars, the figures and summary.json.

config sections (pdo config show prints every field with its description):
"""


def _add_run(parser: argparse.ArgumentParser) -> None:
    from pdo.api import MODES

    parser.epilog = RUN_EPILOG + config_sections()
    add_config_arguments(parser, optional=True, default_help="the embedded Hopper-v5 PDO run")
    parser.add_argument("--run-dir", type=Path, help="default: logging.output_dir/run_id")
    parser.add_argument("--mode", choices=MODES, default="processes",
                        help="processes: the Zenoh service, one process per role (default); "
                             "serial: every role in this process, one round at a time")
    parser.add_argument("--no-local-learners", action="store_true", help="learners join with pdo worker")
    parser.add_argument("--no-local-workers", action="store_true",
                        help="every role (archive, learners, diversifier) joins with pdo worker from other hosts")
    parser.add_argument("--shared-run-dir", action="store_true",
                        help="the workers of other hosts see the run directory (a Slurm job's shared filesystem): "
                             "they log in with the run's credentials from it (pdo worker --shared-run-dir RUN_DIR)")
    parser.add_argument("--max-restarts", type=int, default=3, metavar="N",
                        help="restarts of a crashed local worker (default: 3)")
    parser.add_argument("--resume", type=Path, metavar="RUN_DIR",
                        help="continue the run in RUN_DIR (its config.yaml, archive and learner checkpoints) "
                             "after its coordinator was killed; no config file or --set with it")
    parser.set_defaults(func=run_command)


def run_command(args: argparse.Namespace) -> int:
    from pdo import api

    if args.resume is not None:
        if getattr(args, "config", None) or getattr(args, "set", None) or args.run_dir:
            raise SystemExit("pdo run: --resume takes the run's own config.yaml; give no config, --set or --run-dir")
        if not RunDir(args.resume).is_run():
            raise SystemExit(f"pdo run: {args.resume} holds no {CONFIG}: not a run directory")
        args.run_dir = args.resume
        config = api.resolve_config(RunDir(args.resume).config)
    else:
        config = config_from_args(args)
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s coordinator %(levelname)s %(message)s")
    stop = threading.Event()
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: stop.set())
    try:
        api.run(config, mode=args.mode, run_dir=args.run_dir,
                local_learners=not (args.no_local_learners or args.no_local_workers),
                local_services=not args.no_local_workers, max_restarts=args.max_restarts, stop=stop,
                resume=args.resume is not None, shared_run_dir=args.shared_run_dir)
    except (ValueError, RunDirLocked, RouterStartError) as exc:  # a config that cannot run; a run dir or port in use
        raise SystemExit(f"pdo run: {exc}") from None
    return 0


# ---------------------------------------------------------------------- pdo config


def _add_config(parser: argparse.ArgumentParser) -> None:
    actions = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    summary = "print the resolved config as YAML, each field's description as a comment"
    show = actions.add_parser("show", help=summary, description=summary, formatter_class=FORMATTER,
                              epilog="examples:\n  pdo config show                      the embedded default\n"
                                     "  pdo config show configs/mujoco/hopper-pdo.yaml --set population=3")
    add_config_arguments(show, optional=True, metavar="FILE", default_help="the embedded default run")
    show.set_defaults(func=config_show)


def config_show(args: argparse.Namespace) -> int:
    config = config_from_args(args)
    source = args.config or "the embedded default"
    overrides = "".join(f" --set {o}" for o in args.overrides)
    print(commented_yaml(config, header=f"pdo config show: {source}{overrides}"), end="")
    return 0


# ---------------------------------------------------------------------- the app


@dataclass(frozen=True)
class Subcommand:
    name: str
    summary: str  # the first line of its help, and its line in `pdo --help`
    add_arguments: Callable[[argparse.ArgumentParser], None] | None = None  # a subcommand defined here
    module: str | None = None  # or the module that defines add_arguments and command, imported when chosen

    def build(self, parser: argparse.ArgumentParser) -> None:
        if self.add_arguments is not None:
            self.add_arguments(parser)
            return
        module = importlib.import_module(self.module)
        module.add_arguments(parser)
        parser.set_defaults(func=module.command)


SUBCOMMANDS = (
    Subcommand("run", "run an experiment: host the Zenoh router, start the archive, the learners and the "
               "diversifier, drive the rounds", _add_run),
    Subcommand("worker", "join a running run from this host as one role (archive, learner or diversifier)",
               module="pdo.cli.worker"),
    Subcommand("router", "a Zenoh router for this host, peered with the run's (one router per host)",
               module="pdo.cli.router"),
    Subcommand("status", "list the live actors of a running run", _add_status),
    Subcommand("archive", "read a run's archive, live or from its files: stats, elites, or export every elite",
               _add_archive),
    Subcommand("evaluate", "replay a saved agent (checkpoint, exported elite, or a run's elite): return, length, "
               "descriptor; --video, --acmi", module="pdo.cli.evaluate"),
    Subcommand("train", "train one learner alone (PPO or PPG) with progress, TensorBoard, CSV and checkpoints",
               module="pdo.cli.train"),
    Subcommand("demo", "one diversity phase of PDO on a real task, in one process", module="pdo.cli.demo"),
    Subcommand("dogfight-replay", "fly one scripted dogfight episode; write its 3-D picture and Tacview file",
               module="pdo.envs.dogfight.replay"),
    Subcommand("config", "show a run config resolved, with every field's description", _add_config),
    Subcommand("experiment", "run a matrix of methods x seeds (x tasks) from configs/experiments/, resumable",
               module="pdo.experiments.runner"),
    Subcommand("report", "write an experiment's report.md: the paper's tables and figures beside ours",
               module="pdo.reports.report"),
)
ALIASES = {"pdo-coordinator": "run", "pdo-worker": "worker", "pdo-train": "train", "pdo-demo": "demo",
           "pdo-dogfight-replay": "dogfight-replay", "pdo-experiment": "experiment"}
EPILOG = ("Run 'pdo COMMAND --help' for a command's options.\n\naliases (the same app, the subcommand prepended):\n"
          + "\n".join(f"  {alias:<22}pdo {name}" for alias, name in ALIASES.items()))


def build_parser(load: Iterable[str] | None = None) -> argparse.ArgumentParser:
    """The ``pdo`` parser. ``load``: the subcommands whose arguments are built (default: all); the
    others are listed only, so that choosing one does not import the others' modules."""
    chosen = {s.name for s in SUBCOMMANDS} if load is None else set(load)
    parser = argparse.ArgumentParser(prog="pdo", formatter_class=FORMATTER, epilog=EPILOG,
                                     description="PDO: population-based RL with Phasic Diversity Optimization.")
    parser.add_argument("--version", action="version", version=f"pdo {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for sub in SUBCOMMANDS:
        command = commands.add_parser(sub.name, help=sub.summary, description=textwrap.fill(sub.summary, 79),
                                      formatter_class=FORMATTER)
        if sub.name in chosen:
            sub.build(command)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``pdo``: parse ``argv`` (default ``sys.argv[1:]``) and run the subcommand; returns its exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    first = next((a for a in argv if not a.startswith("-")), None)
    args = build_parser(load=[first] if first else []).parse_args(argv)
    name = " ".join(["pdo", args.command, *([getattr(args, "action", "")] if args.command == "config" else [])])
    try:
        return args.func(args)
    except ConfigError as exc:
        usage_error(f"{name}: {exc}")
    except SystemExit as exc:
        # a subcommand's "SystemExit(message)": the user's input or the run's state, not a crash; exit status
        # 2 as for argparse's own errors, one line on stderr. Integer statuses (a worker's JOIN_REFUSED) stay.
        if isinstance(exc.code, str):
            usage_error(exc.code)
        raise


def usage_error(message: str) -> None:
    """Print ``message`` on one line of stderr and exit with status 2 (:data:`USAGE_ERROR`), from wherever
    ``main`` was called (a console script, ``python -c "...; worker()"``)."""
    print(" ".join(message.split()), file=sys.stderr)
    raise SystemExit(USAGE_ERROR) from None


def _alias(name: str, argv: Sequence[str] | None) -> int:
    return main([name, *(sys.argv[1:] if argv is None else argv)])


def coordinator_alias(argv: Sequence[str] | None = None) -> int:
    """``pdo-coordinator``: ``pdo run`` (with no arguments: the embedded default run)."""
    return _alias("run", argv)


def worker(argv: Sequence[str] | None = None) -> int:
    """``pdo-worker``: ``pdo worker``."""
    return _alias("worker", argv)


def train_alias(argv: Sequence[str] | None = None) -> int:
    """``pdo-train``: ``pdo train``."""
    return _alias("train", argv)


def demo_alias(argv: Sequence[str] | None = None) -> int:
    """``pdo-demo``: ``pdo demo``."""
    return _alias("demo", argv)


def dogfight_replay_alias(argv: Sequence[str] | None = None) -> int:
    """``pdo-dogfight-replay``: ``pdo dogfight-replay``."""
    return _alias("dogfight-replay", argv)


def experiment_alias(argv: Sequence[str] | None = None) -> int:
    """``pdo-experiment``: ``pdo experiment``."""
    return _alias("experiment", argv)


if __name__ == "__main__":
    raise SystemExit(main())
