"""The Zenoh key space of a run: the only place that builds key expressions.

Every key starts with ``pdo/<run_id>/``. See docs/protocol.md for who publishes, who answers
and which message each key carries.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

ROLES = ("coordinator", "archive", "learner", "diversifier")
#: Query: the status of every run on a router (``pdo status`` finds a run id with it)
ANY_RUN_STATUS = "pdo/*/coordinator/status"
_CHUNK = re.compile(r"^[A-Za-z0-9_.-]+$")


def _actor(role: str, index: int) -> str:
    """``role/index`` of one actor, the role checked against ROLES."""
    if role not in ROLES:
        raise ValueError(f"unknown role {role!r}; expected one of {', '.join(ROLES)}")
    return f"{role}/{_chunk(index, 'index')}"


def _chunk(value: str | int, what: str) -> str:
    """One key chunk: a run id, an index, an elite id. No '/', wildcards or spaces, and not '.' or
    '..' (which name directories when a chunk becomes a file name)."""
    text = str(value)
    if not _CHUNK.match(text) or set(text) == {"."}:
        raise ValueError(f"{what} {text!r} may only hold letters, digits, '_', '-' and '.' (and not only dots)")
    return text


def key_safe(text: str, what: str = "id") -> str:
    """``text`` if it can be one chunk of a key expression and a file name; ValueError otherwise."""
    return _chunk(text, what)


@dataclass(frozen=True)
class RunKeys:
    """Key expressions of one run; ``RunKeys("exp1").archive_submit == "pdo/exp1/archive/submit"``."""

    run_id: str

    def __post_init__(self) -> None:
        _chunk(self.run_id, "run_id")

    @property
    def prefix(self) -> str:
        return f"pdo/{self.run_id}"

    # --- archive service (queryables)
    @property
    def archive_submit(self) -> str:
        """Query: AgentSubmission -> SubmitReply (acknowledged, so nothing is lost)."""
        return f"{self.prefix}/archive/submit"

    def archive_submit_from(self, role: str, index: int = 0) -> str:
        """Query: the submissions of one sender (``learner``, ``diversifier``): the key names the
        sender, so that the router's ACL proves who submitted (pdo/wire/identity.py)."""
        return f"{self.archive_submit}/{_actor(role, index)}"

    @property
    def archive_submit_any(self) -> str:
        """The archive's queryable for every sender's key, the bare ``archive_submit`` included."""
        return f"{self.archive_submit}/**"

    @property
    def archive_stats(self) -> str:
        """Query: JSON ArchiveStatsReply; also published after every change."""
        return f"{self.prefix}/archive/stats"

    @property
    def archive_elites(self) -> str:
        """Query: JSON EliteListing (metadata of every elite, no weights)."""
        return f"{self.prefix}/archive/elites"

    def archive_elite(self, elite_id: str) -> str:
        """Query: one elite's full state (EliteBatchReply); tools and the viewer ask here, one shared queue."""
        return f"{self.prefix}/archive/elite/{_chunk(elite_id, 'elite id')}"

    def archive_elite_from(self, elite_id: str, role: str, index: int = 0) -> str:
        """Query: ``archive_elite`` asked by one actor (a learner exploiting): the key names the asker,
        whose queue and budget at the archive are its own (pdo/wire/fair_queue.py)."""
        return f"{self.archive_elite(elite_id)}/{_actor(role, index)}"

    @property
    def archive_elite_any(self) -> str:
        """The archive's queryable for every ``archive_elite(id)``."""
        return f"{self.prefix}/archive/elite/*"

    @property
    def archive_elite_from_any(self) -> str:
        """The archive's queryable for every ``archive_elite_from(id, role, index)``."""
        return f"{self.prefix}/archive/elite/*/*/*"

    @property
    def archive_select(self) -> str:
        """Query: SelectRequest (sample / top / clustered) -> EliteBatchReply; the bare key is for tools
        (one shared queue); the roles ask on ``archive_select_from``."""
        return f"{self.prefix}/archive/select"

    def archive_select_from(self, role: str, index: int = 0) -> str:
        """Query: the selects of one actor: the key names the asker, so that the router's ACL proves
        who asked and the archive queues and budgets each asker apart (pdo/wire/fair_queue.py)."""
        return f"{self.archive_select}/{_actor(role, index)}"

    @property
    def archive_select_any(self) -> str:
        """The archive's queryable for every asker's select key, the bare ``archive_select`` included."""
        return f"{self.archive_select}/**"

    @property
    def archive_command(self) -> str:
        """Pub (coordinator -> archive): Command stop (snapshot and exit), for a remote archive."""
        return f"{self.prefix}/archive/command"

    # --- learners
    def learner(self, index: int) -> str:
        return f"{self.prefix}/learner/{_chunk(index, 'learner index')}"

    def learner_status(self, index: int) -> str:
        """Pub: LearnerStatus (env steps, current fitness)."""
        return f"{self.learner(index)}/status"

    def learner_states(self, index: int) -> str:
        """Pub: StateSample, recent rollout observations for the diversifier."""
        return f"{self.learner(index)}/states"

    def learner_command(self, index: int) -> str:
        """Pub (coordinator -> learner): Command (exploit from an elite, stop)."""
        return f"{self.learner(index)}/command"

    def learner_exploits(self, index: int) -> str:
        """Pub (learner -> coordinator): ExploitReport, the exploitation that actually happened."""
        return f"{self.learner(index)}/exploits"

    @property
    def learner_exploits_all(self) -> str:
        return f"{self.prefix}/learner/*/exploits"

    @property
    def learner_states_all(self) -> str:
        return f"{self.prefix}/learner/*/states"

    @property
    def learner_status_all(self) -> str:
        return f"{self.prefix}/learner/*/status"

    # --- the DvD lockstep (bandit methods only)
    def lockstep_obs(self, index: int) -> str:
        """Pub (learner -> hub): LockstepObs, the raw observations of its next minibatch."""
        return f"{self.learner(index)}/lockstep/obs"

    def lockstep_outputs(self, index: int) -> str:
        """Pub (learner -> hub): LockstepOutputs, its actor's outputs on the step's states."""
        return f"{self.learner(index)}/lockstep/outputs"

    def lockstep_grads(self, index: int) -> str:
        """Pub (hub -> learner): LockstepGrads, its slice of the joint term's output gradient."""
        return f"{self.learner(index)}/lockstep/grads"

    @property
    def lockstep_obs_all(self) -> str:
        return f"{self.prefix}/learner/*/lockstep/obs"

    @property
    def lockstep_outputs_all(self) -> str:
        return f"{self.prefix}/learner/*/lockstep/outputs"

    @property
    def lockstep_states(self) -> str:
        """Pub (hub -> learners): LockstepStates, the step's shared states and lambda."""
        return f"{self.prefix}/coordinator/lockstep/states"

    # --- diversifier
    @property
    def diversifier_status(self) -> str:
        """Pub: DiversifierStatus (phase count, start/end times, determinant)."""
        return f"{self.prefix}/diversifier/status"

    @property
    def diversifier_command(self) -> str:
        return f"{self.prefix}/diversifier/command"

    # --- coordinator
    @property
    def coordinator_join(self) -> str:
        """Query: JoinRequest -> JoinReply (the coordinator assigns learner indices)."""
        return f"{self.prefix}/coordinator/join"

    @property
    def coordinator_round(self) -> str:
        """Pub: RoundStatus (rounds reached, diversity phases due), repeated every second."""
        return f"{self.prefix}/coordinator/round"

    @property
    def coordinator_status(self) -> str:
        """Query: JSON RunStatus (live actors, like ``ray list actors``)."""
        return f"{self.prefix}/coordinator/status"

    # --- liveliness
    def alive(self, role: str, index: int = 0) -> str:
        """Liveliness token of one actor; it vanishes when the process dies."""
        return f"{self.prefix}/alive/{_actor(role, index)}"

    @property
    def alive_all(self) -> str:
        return f"{self.prefix}/alive/**"

    @staticmethod
    def run_id_of(key: str) -> str:
        """``pdo/<run>/...`` -> ``<run>``."""
        parts = str(key).split("/")
        if len(parts) < 3 or parts[0] != "pdo":
            raise ValueError(f"{key!r} is not a PDO key")
        return _chunk(parts[1], "run_id")

    @staticmethod
    def parse_alive(key: str) -> tuple[str, int]:
        """``pdo/<run>/alive/<role>/<i>`` -> ``(role, i)``."""
        parts = str(key).split("/")
        if len(parts) != 5 or parts[0] != "pdo" or parts[2] != "alive" or parts[3] not in ROLES:
            raise ValueError(f"{key!r} is not a liveliness key")
        return parts[3], int(parts[4])
