"""Who may do what on a run's router: one identity per role and a Zenoh ACL derived from the wiring.

The coordinator's router enforces :func:`access_control` (Zenoh 1.x ``access_control``, default
deny). Every permission comes from a port in :data:`pdo.wire.wiring.WIRING`, so the rules cannot drift
from what the roles declare; the few exchanges outside the wiring (liveliness, ``pdo worker``'s
join, run discovery) are listed here. Identities: per-run user names (``learner-0`` ...
``learner-<max_population - 1>``, ``diversifier``, ``archive``, ``coordinator``, ``viewer``) whose
passwords the coordinator writes into the run directory, and certificate common names
(``pdo-learner`` ...; ``deploy/make-certs.sh``) for multi-host TLS runs, where a learner's
certificate names its role, not its index. docs/security.md says what this does and does not cover.

Zenoh 1.10 facts this relies on, each checked on 127.0.0.1 (tests/test_access_control.py):

* a rule matches a message only if one of its key expressions *includes* the message's key (a
  subscription on ``learner/*/status`` needs a rule on ``learner/*/status`` or wider);
* only the router's links to clients are checked, never its own session (the coordinator);
* publishing: ingress ``put`` from the publisher, and egress ``declare_subscriber`` towards it
  for each matching subscription (a declared publisher sends nothing to a subscriber it was
  never told of); subscribing: ingress ``declare_subscriber`` and egress ``put``;
* a query: ingress ``query`` and egress ``reply`` for the caller; ingress ``declare_queryable``,
  egress ``query`` and ingress ``reply`` for the responder. Reply errors are ``reply`` messages
  too; a denied query ends at once without a reply;
* liveliness: ingress ``liveliness_token`` from the holder; ingress
  ``declare_liveliness_subscriber`` and egress ``liveliness_token`` towards a watcher;
* a router with a usrpwd ``dictionary_file`` refuses clients without (or with wrong)
  credentials, and a router without one refuses a client that offers them.
"""

from __future__ import annotations

import dataclasses
import inspect
import itertools
import json
import logging
import os
import secrets
import shutil
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import zenoh

from pdo.config import RunConfig
from pdo.config.methods import method_row
from pdo.records.files import atomic_write_bytes
from pdo.records.run_dir import RunDir
from pdo.wire.keys import ANY_RUN_STATUS, RunKeys
from pdo.wire.transport import Login, RouterAccess
from pdo.wire.wiring import WIRING, Port, watched_keys

log = logging.getLogger(__name__)
ROLES = ("learner", "diversifier", "archive", "coordinator", "viewer")
#: per-run users that are not roles: ``joiner``, a ``pdo worker`` before its index is known (it may find
#: the run and ask to join, nothing else); ``router``, a host's ``pdo router`` peered with the coordinator's
#: (it relays its own host's workers, so it may carry any of this run's keys; the workers behind it log in
#: at it with their own users). Issued where workers share the run directory (a Slurm job's, deploy/slurm/).
RELAYS = ("joiner", "router")
#: the roles that may join a run with `pdo worker` (the coordinator is the run)
WORKERS = ("learner", "diversifier", "archive")
#: what a router identity may relay, in both directions: every kind of message on the run's own keys
RELAYED = ("put", "delete", "declare_subscriber", "query", "reply", "declare_queryable", "liveliness_token",
           "declare_liveliness_subscriber", "liveliness_query")
ANY = "*"  # the learner index of a certificate's identity: any learner
#: the queries a viewer may send: these ports, asked instead of served (the bare keys: the archive gives
#: them one shared queue; the roles ask on keys naming themselves, archive/select/<role>/<i>, each granted
#: only its own, so that one learner's flood fills its own queue and budget only, pdo/wire/fair_queue.py)
VIEWER_READS = (("archive", "stats"), ("archive", "elites"), ("archive", "elite"), ("coordinator", "status"))
_WILD = "ACLANY"  # a key chunk handed to the wiring's key functions, then made a '*'
_SUBSCRIBE = ("inbox", "latest")
_SERVE = ("serve", "serve_json", "serve_batched", "serve_now")


@dataclass(frozen=True, order=True)
class Grant:
    flow: str  # ingress: from the identity to the router; egress: from the router towards it
    message: str  # a Zenoh ACL message kind
    key: str


@dataclass(frozen=True)
class Identity:
    role: str
    index: int | str = 0  # ANY: a certificate's learner, whatever its index

    @property
    def user(self) -> str:
        return f"learner-{self.index}" if self.role == "learner" else self.role


def user_name(role: str, index: int = 0) -> str:
    return Identity(role, index).user


def _wild(key: str) -> str:
    return "/".join("*" if chunk == _WILD else chunk for chunk in key.split("/"))


def _pattern(port: Port, keys: RunKeys, index: int | str) -> str:
    """The key expression of ``port`` for learner ``index``; ANY, a per-learner port's index and extra
    key arguments (an elite id) become ``*``."""
    named = [name for name, p in inspect.signature(port.key).parameters.items()
             if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)][2:]
    index = _WILD if index == ANY or port.per_learner else index
    return _wild(port.key(keys, index, **dict.fromkeys(named, _WILD)))


def _ports(role: str, config: RunConfig) -> tuple[Port, ...]:
    lockstep = method_row(config.method).lockstep
    if role == "viewer":
        served = {(r, p.name): p for r in WIRING for p in WIRING[r] if p.kind in _SERVE}
        return tuple(dataclasses.replace(served[read], kind="ask") for read in VIEWER_READS)
    extra = {"learner": "lockstep_member", "coordinator": "lockstep_hub"}.get(role) if lockstep else None
    return WIRING[role] + (WIRING[extra] if extra else ())


def _subscriptions(config: RunConfig, keys: RunKeys) -> list[str]:
    """Every subscription any role declares, over all learner indices."""
    return sorted({_pattern(p, keys, ANY) for role in ("learner", "diversifier", "archive", "coordinator")
                   for p in _ports(role, config) if p.kind in _SUBSCRIBE})


def _port_grants(kind: str, key: str, subscriptions: Iterable[str]) -> list[Grant]:
    if kind == "publish":
        expr = zenoh.KeyExpr(key)
        return [Grant("ingress", "put", key), *(Grant("egress", "declare_subscriber", s) for s in subscriptions
                                                if zenoh.KeyExpr(s).intersects(expr))]
    if kind in _SUBSCRIBE:
        return [Grant("ingress", "declare_subscriber", key), Grant("egress", "put", key)]
    if kind in _SERVE:
        return [Grant("ingress", "declare_queryable", key), Grant("egress", "query", key),
                Grant("ingress", "reply", key)]
    if kind == "ask":
        return [Grant("ingress", "query", key), Grant("egress", "reply", key)]
    raise ValueError(f"unknown port kind {kind!r}")


def _watch(key: str) -> list[Grant]:
    return [Grant("ingress", "declare_liveliness_subscriber", key), Grant("ingress", "liveliness_query", key),
            Grant("egress", "liveliness_token", key)]


def grants(config: RunConfig, identity: Identity, joins: bool = False) -> set[Grant]:
    """Everything ``identity`` may do on the run's router. ``joins``: it may also find the run and ask
    the coordinator for an index (``pdo worker``, for certificate identities)."""
    keys, role, index = RunKeys(config.run_id), identity.role, identity.index
    if role == "joiner":
        return {Grant("ingress", "query", ANY_RUN_STATUS), Grant("egress", "reply", keys.coordinator_status),
                *_port_grants("ask", keys.coordinator_join, ())}
    if role == "router":
        return {Grant(flow, message, key) for flow in ("ingress", "egress") for message in RELAYED
                for key in (f"{keys.prefix}/**", ANY_RUN_STATUS)}
    subscriptions = _subscriptions(config, keys)
    out = {g for port in _ports(role, config)
           for g in _port_grants(port.kind, _pattern(port, keys, index), subscriptions)}
    if role != "viewer":
        out.add(Grant("ingress", "liveliness_token", _wild(keys.alive(role, _WILD if index == ANY else index))))
        out.update(g for key in watched_keys(role, keys) for g in _watch(key))
    if role == "viewer" or joins:  # ANY_RUN_STATUS is asked with a wildcard and answered on the run's key
        out.update({Grant("ingress", "query", ANY_RUN_STATUS), Grant("egress", "reply", keys.coordinator_status)})
    if joins:
        out.update(_port_grants("ask", keys.coordinator_join, ()))
    return out


def user_identities(config: RunConfig, relays: bool = False) -> list[Identity]:
    """Every per-run user; ``relays``: with the joiner and the router (workers sharing the run directory)."""
    return [*(Identity("learner", i) for i in range(config.max_population)),
            *(Identity(role) for role in (*ROLES, *(RELAYS if relays else ())) if role != "learner")]


def _subjects(config: RunConfig, relays: bool = False) -> list[tuple[dict, set[Grant]]]:
    """(subject, grants): every per-run user, then every role's certificate common name."""
    users = [({"id": f"user {i.user}", "usernames": [i.user]}, grants(config, i))
             for i in user_identities(config, relays)]
    certs = [({"id": f"cert pdo-{role}", "cert_common_names": [f"pdo-{role}"]},
              grants(config, Identity(role, ANY if role == "learner" else 0), joins=role in WORKERS))
             for role in ROLES]  # the workers may join with `pdo worker`
    return users + certs


def access_control(config: RunConfig, relays: bool = False) -> dict:
    """The router's ``access_control`` section for this run: deny, except each identity's grants."""
    rules, subjects, policies = [], [], []
    for subject, granted in _subjects(config, relays):
        ids = []
        for (flow, message), group in itertools.groupby(sorted(granted), key=lambda g: (g.flow, g.message)):
            ids.append(f"{subject['id']}: {flow} {message}")
            rules.append({"id": ids[-1], "permission": "allow", "flows": [flow], "messages": [message],
                          "key_exprs": sorted({g.key for g in group})})
        subjects.append(subject)
        policies.append({"rules": ids, "subjects": [subject["id"]]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}


def credentials(config: RunConfig, secret: Callable[[], str] = lambda: secrets.token_hex(16),
                relays: bool = False) -> dict:
    """A fresh password for every per-run user (hex: no ':' or newline, which the dictionary file separates)."""
    return {"run_id": config.run_id, "users": {i.user: secret() for i in user_identities(config, relays)}}


def _write_private(path: Path, text: str) -> None:
    # created 0600 first: atomic_write_bytes keeps the mode of the file it replaces
    os.close(os.open(path, os.O_WRONLY | os.O_CREAT, 0o600))
    os.chmod(path, 0o600)
    atomic_write_bytes(path, text.encode())


def prepare(config: RunConfig, run_dir: Path, remote_workers: bool = False,
            shared_run_dir: bool = False) -> RouterAccess | None:
    """Write the run's access files (fresh passwords each start) and return what its router loads;
    None when the run has no generated ACL. An earlier start's files always go: its workers must
    not get back in, and a router without a dictionary refuses clients that offer credentials.
    ``shared_run_dir``: the workers of other hosts read their credentials from ``run_dir`` (a
    filesystem they share: a Slurm job's), so per-run users work for them too."""
    paths = RunDir(run_dir)
    directory = paths.access
    shutil.rmtree(directory, ignore_errors=True)
    mode = "off" if not config.zenoh.access_control else "certs" if config.zenoh.config_file else (
        "off" if remote_workers and not shared_run_dir else "users")
    if mode == "off":
        if config.zenoh.access_control:
            log.warning("workers from other hosts over plain TCP cannot get this run's credentials: no access control "
                        "(use TLS with per-role certificates, deploy/README.md)")
        return None
    directory.mkdir(mode=0o700)
    os.chmod(directory, 0o700)  # whatever the umask
    acl = access_control(config, relays=shared_run_dir)
    _write_private(paths.acl, json.dumps(acl, indent=1))
    if mode == "certs":  # the user's Zenoh file authenticates (mutual TLS): subjects by common name
        return RouterAccess(acl)
    issued = credentials(config, relays=shared_run_dir)
    _write_private(paths.dictionary, "".join(f"{user}:{pw}\n" for user, pw in issued["users"].items()))
    _write_private(paths.credentials, json.dumps(issued, indent=1))
    return RouterAccess(acl, paths.dictionary.resolve())


def load_login(path: Path, role: str, index: int = 0) -> Login:
    """``role``'s user and password from a credentials file."""
    users = json.loads(Path(path).read_text())["users"]
    user = user_name(role, index)
    if user not in users:
        raise ValueError(f"{path} has no credentials for {user}")
    return user, users[user]


def login(run_dir: Path, role: str, index: int = 0) -> Login | None:
    """A worker's credentials from its run directory; None when the run has none (no generated ACL)."""
    path = RunDir(run_dir).credentials
    return load_login(path, role, index) if path.exists() else None
