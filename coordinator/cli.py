"""Command-line clients of a running (or finished) run, over Zenoh.

    pdo status --connect tcp/127.0.0.1:7447 [--run-id ID]        # live actors, like `ray list actors`
    pdo archive stats --connect ...                              # JSON: num_elites, coverage, qd_score, ...
    pdo archive elites --connect ...                             # JSON: every elite's metadata
    pdo archive export OUT_DIR --connect ...                     # every elite's full state, one file each
    pdo-worker --connect tcp/HOST:7447 --role learner            # join a running coordinator's run

Without ``--run-id`` the first run that answers on the router is used.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import sys
import time
from pathlib import Path

import yaml
import zenoh

from pdo import protocol
from pdo.config import ZenohConfig
from pdo.keys import RunKeys
from pdo.protocol import EliteBatchReply, JoinReply, JoinRequest
from pdo.transport import RefusedError, TransportError, open_client, request, request_json

JOIN_REFUSED = 3  # exit status of a worker the coordinator turned away
MODULES = {"learner": "pdo.learner.worker", "diversifier": "pdo.diversifier.worker",
           "archive": "pdo.archive_service.worker"}


def _session(connect: list[str], zenoh_config: Path | None = None) -> zenoh.Session:
    return open_client(ZenohConfig(connect=connect, config_file=zenoh_config), connect)


def discover_run(session: zenoh.Session, timeout: float = 5.0) -> str:
    """The run id of the first coordinator that answers on this router."""
    for reply in session.get("pdo/*/coordinator/status", timeout=timeout):
        if reply.ok is not None:
            return str(reply.ok.key_expr).split("/")[1]
    raise TransportError("no PDO coordinator answered on this router")


def _keys(session: zenoh.Session, run_id: str | None) -> RunKeys:
    return RunKeys(run_id or discover_run(session))


def status(args: argparse.Namespace) -> int:
    session = _session(args.connect, args.zenoh_config)
    try:
        keys = _keys(session, args.run_id)
        data = request_json(session, keys.coordinator_status)
        if args.json:
            print(json.dumps(data, indent=2))
            return 0
        print(f"run {data['run_id']}: {data['elapsed_s']:.0f} s")
        header = ("role", "index", "host", "pid", "alive", "env steps", "fitness", "restarts")
        print("{:<12}{:>6}  {:<16}{:>8}{:>7}{:>11}{:>10}{:>10}".format(*header))
        for actor in data["actors"]:
            fitness = "" if actor["fitness"] is None else f"{actor['fitness']:.1f}"
            print(f"{actor['role']:<12}{actor['index']:>6}  {actor['host']:<16}{actor['pid']:>8}"
                  f"{'yes' if actor['alive'] else 'no':>7}{actor['env_steps']:>11}{fitness:>10}{actor['restarts']:>10}")
        return 0
    finally:
        session.close()


def archive(args: argparse.Namespace) -> int:
    session = _session(args.connect, args.zenoh_config)
    try:
        keys = _keys(session, args.run_id)
        if args.what in ("stats", "elites"):
            key = keys.archive_stats if args.what == "stats" else keys.archive_elites
            print(json.dumps(request_json(session, key), indent=2))
            return 0
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        listing = request_json(session, keys.archive_elites)
        (out / "elites.json").write_text(json.dumps(listing, indent=2))
        for elite in listing["elites"]:
            reply = request(session, keys.archive_elite(elite["id"]), None, EliteBatchReply, timeout=30.0)
            (out / f"{elite['id']}.msg").write_bytes(protocol.encode(reply))
        print(f"exported {len(listing['elites'])} elites to {out}")
        return 0
    finally:
        session.close()


def _join(args: argparse.Namespace) -> tuple[RunKeys, JoinReply]:
    """Ask the coordinator to join, retrying until ``--wait`` runs out (a worker may start first)."""
    join = JoinRequest(role=args.role, host=socket.gethostname(), pid=os.getpid(), requested_index=args.index)
    deadline = time.monotonic() + args.wait
    while True:
        try:
            session = _session(args.connect, args.zenoh_config)
            try:
                keys = _keys(session, args.run_id)
                return keys, request(session, keys.coordinator_join, join, JoinReply, timeout=10.0)
            finally:
                session.close()
        except RefusedError as exc:
            raise SystemExit(f"pdo-worker: the coordinator refused the request: {exc}") from None
        except (TransportError, zenoh.ZError) as exc:
            if time.monotonic() > deadline:
                raise SystemExit(f"pdo-worker: no coordinator to join at {', '.join(args.connect)}: {exc}") from None
            time.sleep(1.0)


def worker(argv: list[str] | None = None) -> None:
    """``pdo-worker``: ask the coordinator for a role index and the run's config, then become that worker."""
    parser = argparse.ArgumentParser(prog="pdo-worker", description="join a running PDO run")
    parser.add_argument("--connect", action="append", required=True, help="router endpoint, e.g. tcp/HOST:7447")
    parser.add_argument("--role", choices=sorted(MODULES), default="learner")
    parser.add_argument("--run-id")
    parser.add_argument("--index", type=int, help="ask for this learner index")
    parser.add_argument("--run-dir", type=Path, help="local folder for checkpoints (default runs/<run>-<host>)")
    parser.add_argument("--zenoh-config", type=Path, help="this host's Zenoh JSON5 (TLS): deploy/zenoh/worker.json5")
    parser.add_argument("--wait", type=float, default=60.0, metavar="SECONDS",
                        help="how long to wait for the router and the coordinator to come up")
    args = parser.parse_args(argv)
    keys, reply = _join(args)
    if not reply.accepted:  # its own exit status, so systemd does not retry (RestartPreventExitStatus)
        print(f"pdo-worker: the coordinator refused: {reply.reason}", file=sys.stderr)
        raise SystemExit(JOIN_REFUSED)
    run_dir = args.run_dir or Path("runs") / f"{keys.run_id}-{socket.gethostname()}-{args.role}-{reply.index}"
    run_dir.mkdir(parents=True, exist_ok=True)
    config = yaml.safe_load(reply.config_yaml)
    # the router's own Zenoh file (its TLS keys) means nothing here: use this host's
    config.setdefault("zenoh", {})["config_file"] = str(args.zenoh_config.resolve()) if args.zenoh_config else None
    (run_dir / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
    command = [sys.executable, "-m", MODULES[args.role], "--config", str(run_dir / "config.yaml"),
               "--run-dir", str(run_dir)]
    if args.role == "learner":
        command += ["--index", str(reply.index), "--start-from-archive"]
    for endpoint in args.connect:
        command += ["--connect", endpoint]
    print(f"joined run {keys.run_id} as {args.role} {reply.index}; run directory {run_dir}", flush=True)
    os.execv(sys.executable, command)  # a fresh interpreter: no Zenoh state carried over


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="pdo", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    status_cmd = commands.add_parser("status", help="list the run's live actors")
    archive_cmd = commands.add_parser("archive", help="read the run's archive")
    archive_cmd.add_argument("what", choices=["stats", "elites", "export"])
    archive_cmd.add_argument("out", nargs="?", default="archive-export", help="export: output folder")
    for command in (status_cmd, archive_cmd):
        command.add_argument("--connect", action="append", required=True)
        command.add_argument("--run-id")
        command.add_argument("--json", action="store_true", help="status: print the raw JSON")
        command.add_argument("--zenoh-config", type=Path, help="a Zenoh JSON5 file (TLS)")
    args = parser.parse_args(argv)
    try:
        code = status(args) if args.command == "status" else archive(args)
    except (TransportError, zenoh.ZError) as exc:
        raise SystemExit(f"pdo {args.command}: {exc}") from None
    raise SystemExit(code)


if __name__ == "__main__":
    main()
