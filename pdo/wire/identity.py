"""Who sent a message: the key names the sender, the body never does (pure).

Each learner publishes on keys of its own index (``pdo/<run>/learner/<i>/...``) and submits on a
key of its own (``pdo/<run>/archive/submit/learner/<i>``; the diversifier on
``.../archive/submit/diversifier/0``); with the run's ACL the router lets login ``learner-<i>``
use only those (pdo/wire/access.py), so the key is what the credentials prove. A message's body may
repeat the index (``LearnerStatus.learner``, ``AgentSubmission.info.learner``): a body that names
someone else than its key is refused by every receiver (pdo/wire/bus.py), and counted, for a learner
that may write its own keys could otherwise speak for learner 2 and hold every round for it.

Queries to the archive name their asker the same way (``.../archive/select/<role>/<i>``,
``.../archive/elite/<id>/<role>/<i>``): the archive gives each asker a queue and a budget of its
own (pdo/wire/fair_queue.py), so one learner's flood cannot hold another's queries.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TypeVar

from pdo.wire.keys import ROLES
from pdo.wire.protocol import AgentSubmission, Message

T = TypeVar("T")
Sender = tuple[str, int]  # (role, index)
#: the asker of a key that names nobody (tools, the viewer): one queue shared by all of them
ANONYMOUS = ""
#: archive queries whose key ends in the sender's ``<role>/<i>``, and their length in chunks with it
_SENDER_SUFFIXED = {"submit": 6, "select": 6, "elite": 7}


def sender_of_key(key: str) -> Sender | None:
    """The sender a key names: ``learner/<i>/...``, ``archive/submit/<role>/<i>``,
    ``archive/select/<role>/<i>`` and ``archive/elite/<id>/<role>/<i>``; None for any other key (the
    bare ``archive/submit``, ``archive/select`` and ``archive/elite/<id>`` of tools name nobody)."""
    parts = str(key).split("/")
    if len(parts) >= 4 and parts[0] == "pdo" and parts[2] == "learner" and _digits(parts[3]):
        return "learner", int(parts[3])
    if (len(parts) >= 4 and parts[0] == "pdo" and parts[2] == "archive"
            and len(parts) == _SENDER_SUFFIXED.get(parts[3]) and _digits(parts[-1])):
        return parts[-2], int(parts[-1])
    return None


def _digits(chunk: str) -> bool:
    return chunk.isascii() and chunk.isdigit()  # not str.isdigit alone: int("²") raises


def asker_of_key(key: str, max_population: int | None = None) -> str:
    """The queue a query's key names: ``learner/<i>`` (i below ``max_population``), ``diversifier/0``,
    ``coordinator/0``; ANONYMOUS for a key that names nobody, and for a role or an index no run has
    (a client without the ACL could otherwise open a queue per made-up index)."""
    sender = sender_of_key(key)
    if sender is None:
        return ANONYMOUS
    role, index = sender
    if role not in ROLES or (role != "learner" and index != 0) or (
            max_population is not None and index >= max_population):
        return ANONYMOUS
    return f"{role}/{index}"


def learner_of_key(key: str) -> int | None:
    sender = sender_of_key(key)
    return sender[1] if sender is not None and sender[0] == "learner" else None


def disagreement(key: str, message: Message) -> str | None:
    """Why ``message`` cannot have come from the sender ``key`` names; None when they agree (or the
    message names no sender). A learner's submission is its own, evaluated agent (origin reward, no
    parent); the diversifier's names no learner."""
    if isinstance(message, AgentSubmission):
        return _submission(key, message)
    if "learner" not in type(message).model_fields:
        return None
    named, claimed = learner_of_key(key), message.learner
    if claimed != named:
        who = "no learner" if named is None else f"learner {named}"
        return f"{message.TYPE} names learner {claimed} on a key of {who} ({key})"
    return None


def _submission(key: str, submission: AgentSubmission) -> str | None:
    sender, info = sender_of_key(key), submission.info
    named = sender[1] if sender is not None and sender[0] == "learner" else None
    if info.learner != named:
        who = "no learner" if named is None else f"learner {named}"
        return f"the submission names learner {info.learner} on a key of {who} ({key})"
    if sender is not None and sender[0] == "learner" and (info.origin != "reward" or submission.parent is not None):
        return f"a learner submits its own evaluated agents (origin reward, no parent), not origin {info.origin}"
    return None


def by_learner(latest: Mapping[str, T]) -> dict[int, T]:
    """``{key: value}`` of a per-learner subscription -> ``{index its key names: value}``."""
    return {index: message for key, message in latest.items() if (index := learner_of_key(key)) is not None}
