"""This process's byte cap per kind of message, checked before a message is parsed (issue 29, item 3).

The defaults of ``zenoh.message_caps``; each process of a run sets its config's
(``pdo.wire.process.apply_message_caps``). Process state, apart from the message schemas in pdo/wire/protocol.py.
"""

from __future__ import annotations

from pdo.wire import codec

_SMALL = 1 << 20
#: the most bytes a message of each kind may take, checked before it is parsed when the receiver names
#: the kind it expects (every port does); other kinds: codec.MAX_MESSAGE_BYTES (an agent's size is the
#: run's layout, AgentSchema.check_state). The defaults of ``zenoh.message_caps``; a process of a run
#: sets its config's with :func:`set_message_caps` (issue 29, item 3).
_SMALL_KINDS = ("learner_status", "exploit_report", "command", "round_status", "diversifier_status",
                "join_request", "select_request", "submit_reply")
_LOCKSTEP_KINDS = ("lockstep_obs", "lockstep_outputs")
MESSAGE_BYTE_CAPS: dict[str, int] = {}


def set_message_caps(small: int = _SMALL, state_sample: int = 64 << 20, lockstep: int = 256 << 20) -> None:
    """This process's caps per kind of message, in bytes (each at most codec.MAX_MESSAGE_BYTES)."""
    caps = {**dict.fromkeys(_SMALL_KINDS, small), "state_sample": state_sample,
            **dict.fromkeys(_LOCKSTEP_KINDS, lockstep)}
    if not all(0 < cap <= codec.MAX_MESSAGE_BYTES for cap in caps.values()):
        raise ValueError(f"message caps must be within 1 and {codec.MAX_MESSAGE_BYTES} bytes, got {caps}")
    MESSAGE_BYTE_CAPS.clear()
    MESSAGE_BYTE_CAPS.update(caps)


set_message_caps()
