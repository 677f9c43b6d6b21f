"""Who sent a message: the key names the sender, the body never does (pure).

Each learner publishes on keys of its own index (``pdo/<run>/learner/<i>/...``) and submits on a
key of its own (``pdo/<run>/archive/submit/learner/<i>``; the diversifier on
``.../archive/submit/diversifier/0``); with the run's ACL the router lets login ``learner-<i>``
use only those (pdo/access.py), so the key is what the credentials prove. A message's body may
repeat the index (``LearnerStatus.learner``, ``AgentSubmission.info.learner``): a body that names
someone else than its key is refused by every receiver (pdo/bus.py), and counted, for a learner
that may write its own keys could otherwise speak for learner 2 and hold every round for it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TypeVar

from .protocol import AgentSubmission, Message

T = TypeVar("T")
Sender = tuple[str, int]  # (role, index)


def sender_of_key(key: str) -> Sender | None:
    """The sender a key names: ``learner/<i>/...`` and ``archive/submit/<role>/<i>``; None for any
    other key (the bare ``archive/submit`` of tools names nobody)."""
    parts = str(key).split("/")
    if len(parts) >= 4 and parts[0] == "pdo" and parts[2] == "learner" and parts[3].isdigit():
        return "learner", int(parts[3])
    if len(parts) == 6 and parts[0] == "pdo" and parts[2:4] == ["archive", "submit"] and parts[5].isdigit():
        return parts[4], int(parts[5])
    return None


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
