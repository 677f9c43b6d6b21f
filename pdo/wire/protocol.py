"""Versioned wire messages: every value that crosses a process boundary is one of these.

A message is a pydantic model encoded as a frame (:mod:`pdo.wire.frame`): a msgpack header, a map that
carries its ``type`` and its ``schema_version``, then the raw bytes of its tensors at aligned
offsets, which the receiver reads in place. Tensors (weights, optimiser state, normaliser
statistics, observations) are :class:`WireTensor`: dtype, shape and little-endian raw bytes,
validated on decode (allowed dtype, byte count, size limit, finiteness). Nothing here unpickles.
Replies meant for any Zenoh client (``stats``, ``elites``, ``status``) also have a JSON form (:func:`to_json`).

Compatibility rule: a decoder accepts framed messages of its own schema version or older; a field
added later must have a default, so older senders stay readable. Messages of versions 1-4 were one
msgpack map, with tensors inside it; they are refused with both versions named.
"""

from __future__ import annotations

import json
import math
from typing import Annotated, Any, ClassVar, Literal, TypeVar

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from pdo.wire import codec, frame
from pdo.wire.keys import key_safe
from pdo.wire.message_caps import MESSAGE_BYTE_CAPS, set_message_caps  # noqa: F401  (decode's caps; re-exported)

# the tensor types live in wire_tensor; messages' users import them from here as well
from pdo.wire.wire_tensor import (  # noqa: F401
    MAX_TENSORS_PER_DICT,
    TensorDict,
    WireTensor,
    check_tensor_dict,
    checked_tensor,
    numpy_dict,
    tensor_dict,
)

#: 2 (2026-12-15): rounds (learner_status.evaluations, round_status, exploit_report, command.round),
#: partial agents (select_request.parts, agent_submission.parent), raw and offset QD-scores.
#: 3: agent_submission.state_version removed (it was stored, never read); older senders' value is dropped.
#: 4: the DvD lockstep (lockstep_obs, lockstep_states, lockstep_outputs, lockstep_grads) and the
#: learner_status lockstep counters
#: 5: framed (pdo/wire/frame.py): tensors out of the msgpack, read in place; unframed payloads refused
SCHEMA_VERSION = 5
FIRST_FRAMED_VERSION = 5
#: fields a version no longer has: ``(type, field) -> last version that had it``, dropped on decode
_REMOVED_FIELDS = {("agent_submission", "state_version"): 2}

Origin = Literal["reward", "diversity"]
Role = Literal["coordinator", "archive", "learner", "diversifier"]


class ProtocolError(ValueError):
    """A payload that is not a valid PDO message (garbled, truncated, foreign, too new, invalid)."""


def _finite(value: float | None, what: str) -> float | None:
    if value is not None and not math.isfinite(value):
        raise ValueError(f"{what} must be finite, got {value}")
    return value


#: an elite or request id: one key chunk (``archive/elite/<id>``) and a file name (``pdo archive export``)
Id = Annotated[str, Field(min_length=1, max_length=128), AfterValidator(key_safe)]

class Message(BaseModel):
    """Base of all messages; subclasses set ``TYPE`` and are registered for :func:`decode`."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    TYPE: ClassVar[str] = ""
    JSON: ClassVar[bool] = False
    schema_version: int = Field(SCHEMA_VERSION, ge=1)

    _registry: ClassVar[dict[str, type[Message]]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if cls.TYPE:
            if cls.TYPE in Message._registry:
                raise TypeError(f"message type {cls.TYPE!r} registered twice")
            Message._registry[cls.TYPE] = cls


# ---------------------------------------------------------------- archive


class EliteInfo(BaseModel):
    """Metadata of one archive elite (no weights)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    id: Id
    fitness: float
    descriptor: list[float] | None = None
    origin: Origin = "reward"
    learner: int | None = Field(None, ge=0)
    step: int = Field(0, ge=0)
    time: float = 0.0
    cell: int | None = Field(None, ge=0)

    @field_validator("fitness", "time")
    @classmethod
    def _finite_number(cls, value: float) -> float:
        return _finite(value, "value")

    @field_validator("descriptor")
    @classmethod
    def _finite_descriptor(cls, value: list[float] | None) -> list[float] | None:
        if value is not None and not all(math.isfinite(v) for v in value):
            raise ValueError("descriptor must be finite")
        return value


class AgentSubmission(Message):
    """Learner/diversifier -> archive: an evaluated agent with its full learner state."""

    TYPE: ClassVar[str] = "agent_submission"
    request_id: Id = Field(description="Idempotency key of this submission.")
    info: EliteInfo
    state: TensorDict = Field(description="Policy, value, optimiser and normaliser tensors (with ``parent``: "
                              "only the policy and observation-statistics tensors).")
    parent: Id | None = Field(
        None,
        description="A diversified agent: the elite it was made from. Its state then holds only what the "
        "diversity phase changed (policy.*, obs_norm.*); the archive completes it from the parent's state.")

    @field_validator("state")
    @classmethod
    def _state(cls, value: TensorDict) -> TensorDict:
        return check_tensor_dict(value, "state")


class SubmitReply(Message):
    TYPE: ClassVar[str] = "submit_reply"
    request_id: Id
    elite_id: Id
    inserted: bool
    cell: int | None = Field(None, ge=0)


class ArchiveStatsReply(Message):
    TYPE: ClassVar[str] = "archive_stats"
    JSON: ClassVar[bool] = True
    kind: Literal["grid", "priority"]
    num_elites: int = Field(ge=0)
    num_cells: int = Field(ge=1, description="Cells of the grid, or capacity of the priority queue.")
    coverage: float = Field(ge=0, le=1)
    qd_score: float = Field(description="Sum over elites of fitness - qd_offset (the paper's QD-score with a "
                            "fixed offset, archive.qd_offset).")
    # defaults keep replies of older senders (before the raw score) readable; None: not reported
    qd_score_raw: float | None = Field(None, description="Sum over elites of fitness.")
    qd_offset: float | None = Field(None, description="Subtracted from each fitness in qd_score.")
    qd_score_min: float | None = Field(
        None, description="Sum over elites of fitness - the archive's min fitness: the paper's footnote "
        "('offset by minimum rewards across all agents in the archive') read as a data-dependent offset.")
    max_fitness: float | None = None
    min_fitness: float | None = None
    mean_fitness: float | None = None
    num_submissions: int = Field(0, ge=0)
    num_inserted: int = Field(0, ge=0)
    num_misattributed: int = Field(0, ge=0, description="Submissions refused because their body named another "
                                   "sender than their key (pdo/wire/identity.py).")
    # the archive's fair queues (archive.queries, pdo/wire/fair_queue.py); 0 from older senders
    num_queries_busy: int = Field(0, ge=0, description="Queries refused at once: their asker already had "
                                  "archive.queries.per_asker queued.")
    num_queries_expired: int = Field(0, ge=0, description="Queries finished uncomputed: queued longer than "
                                     "archive.queries.max_age_s, their asker had given up.")
    num_queries_over_budget: int = Field(0, ge=0, description="Selects and elite fetches refused: their identity "
                                         "had spent archive.queries.select_states.")
    time: float = 0.0

    @field_validator("qd_score", "qd_score_raw", "qd_offset", "qd_score_min", "max_fitness", "min_fitness",
                     "mean_fitness", "time")
    @classmethod
    def _finite_number(cls, value: float | None) -> float | None:
        return _finite(value, "value")


class EliteListing(Message):
    TYPE: ClassVar[str] = "elite_listing"
    JSON: ClassVar[bool] = True
    kind: Literal["grid", "priority"]
    dims: list[int] | None = None
    elites: list[EliteInfo] = Field(default_factory=list)



class SelectRequest(Message):
    """Read agents: ``sample`` (exploitation), ``top`` or ``clustered`` (the diversifier).

    ``parts``: ``full`` states, only the ``policy`` part (``pdo.agent.layout.POLICY_PREFIXES``), or ``info``
    (ids and fitness, no tensors). ``clusters``: for ``clustered``, the number of k-means
    clusters (default ``k``); with fewer places than clusters, ``k`` of the cluster bests are
    drawn uniformly."""

    TYPE: ClassVar[str] = "select_request"
    mode: Literal["sample", "top", "clustered"]
    k: int = Field(ge=1, le=4096)
    seed: int | None = Field(None, ge=0)
    parts: Literal["full", "policy", "info"] = "full"
    clusters: int | None = Field(None, ge=1, le=4096)

    @model_validator(mode="after")
    def _clusters_cover_k(self) -> SelectRequest:
        if self.clusters is not None and (self.mode != "clustered" or self.clusters < self.k):
            raise ValueError("clusters is for mode clustered and must be >= k")
        return self


class EliteState(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    info: EliteInfo
    state: TensorDict

    @field_validator("state")
    @classmethod
    def _state(cls, value: TensorDict) -> TensorDict:
        return check_tensor_dict(value, "state")


class EliteBatchReply(Message):
    TYPE: ClassVar[str] = "elite_batch"
    elites: list[EliteState] = Field(default_factory=list)


class ErrorReply(Message):
    TYPE: ClassVar[str] = "error"
    JSON: ClassVar[bool] = True
    error: str = Field(min_length=1)


# ---------------------------------------------------------------- learners and diversifier


#: the longest ``disk_error`` a learner reports (a status stays small)
DISK_ERROR_MAX = 300


class LearnerStatus(Message):
    TYPE: ClassVar[str] = "learner_status"
    JSON: ClassVar[bool] = True
    learner: int = Field(ge=0)
    env_steps: int = Field(ge=0)
    iteration: int = Field(0, ge=0)
    fitness: float | None = Field(None, description="The latest evaluation.")
    evaluations: int = Field(0, ge=0, description="Evaluations so far (one before training, then one every "
                             "eval_interval iterations): rounds.")
    finished: bool = Field(False, description="At its budget: it evaluates no more.")
    time: float = 0.0
    lockstep_steps: int = Field(0, ge=0, description="DvD methods: minibatch steps taken in the lockstep.")
    lockstep_missed: int = Field(0, ge=0, description="Steps taken without the joint term (no answer in time).")
    lockstep_wait_s: float = Field(0.0, ge=0, description="Wall time spent waiting for the lockstep hub.")
    disk_error: str | None = Field(None, max_length=DISK_ERROR_MAX, description="What the learner could not write "
                                   "lately (a full disk): it trains on and retries; None: everything is written.")

    @field_validator("fitness", "time", "lockstep_wait_s")
    @classmethod
    def _finite_number(cls, value: float | None) -> float | None:
        return _finite(value, "value")


class StateSample(Message):
    """Learner -> diversifier: recent raw (unnormalised) rollout observations, shape (N, obs_dim)."""

    TYPE: ClassVar[str] = "state_sample"
    learner: int = Field(ge=0)
    env_steps: int = Field(ge=0)
    obs: WireTensor

    @field_validator("obs")
    @classmethod
    def _two_dimensional(cls, value: WireTensor) -> WireTensor:
        if len(value.shape) != 2:
            raise ValueError(f"obs must have shape (N, obs_dim), got {value.shape}")
        return value


class Command(Message):
    """Coordinator -> worker."""

    TYPE: ClassVar[str] = "command"
    action: Literal["exploit", "stop"]
    elite_id: Id | None = None
    reason: str = ""
    round: int | None = Field(None, ge=1, description="The round that decided an exploitation.")

    @model_validator(mode="after")
    def _exploit_needs_elite(self) -> Command:
        if self.action == "exploit" and self.elite_id is None:
            raise ValueError("an exploit command needs elite_id")
        return self


class ExploitReport(Message):
    """Learner -> coordinator: the exploitation that actually happened (or why none did)."""

    TYPE: ClassVar[str] = "exploit_report"
    JSON: ClassVar[bool] = True
    learner: int = Field(ge=0)
    round: int | None = Field(None, ge=1)
    requested: str = Field(min_length=1, max_length=128, description="The elite the coordinator chose.")
    loaded: str | None = Field(None, min_length=1, max_length=128,
                               description="The elite whose state the learner took (another sample if the "
                               "requested one had been evicted); None: no exploitation.")
    fitness: float | None = None
    env_steps: int = Field(0, ge=0)
    detail: str = Field("", max_length=1000)

    @field_validator("fitness")
    @classmethod
    def _finite_number(cls, value: float | None) -> float | None:
        return _finite(value, "fitness")


class RoundStatus(Message):
    """Coordinator -> diversifier (and any client): the run's rounds, repeated every second so a
    worker that subscribes late still learns of the phase it owes."""

    TYPE: ClassVar[str] = "round_status"
    JSON: ClassVar[bool] = True
    round: int = Field(0, ge=0, description="Rounds reached so far.")
    env_steps: int = Field(0, ge=0, description="The slowest training learner's env steps at that round.")
    started: bool = Field(False, description="Past the start (archive >= M, steps >= start_steps).")
    phases_due: int = Field(0, ge=0, description="Rounds so far that called for a diversity phase.")
    last_phase_round: int | None = Field(None, ge=1, description="The latest round that called for one.")
    exploitations: int = Field(0, ge=0)


class DiversifierStatus(Message):
    TYPE: ClassVar[str] = "diversifier_status"
    JSON: ClassVar[bool] = True
    phase: int = Field(ge=0)
    round: int | None = Field(None, ge=1, description="The round this phase answers.")
    rounds_skipped: int = Field(0, ge=0, description="Rounds that called for a phase while one was running.")
    started_at: float
    ended_at: float | None = None
    agents: list[str] = Field(default_factory=list)
    logdet_before: float | None = None
    logdet_after: float | None = None
    submitted: int = Field(0, ge=0)
    inserted: int = Field(0, ge=0)
    grad_norm: float | None = Field(None, description="The objective's gradient norm, mean over the phase's steps.")
    distance_after: float | None = Field(None, description="Mean pairwise action distance after the phase.")
    misattributed: int = Field(0, ge=0, description="State samples dropped because their body named another "
                               "learner than their key (pdo/wire/identity.py).")


# ---------------------------------------------------------------- coordinator


class JoinRequest(Message):
    TYPE: ClassVar[str] = "join_request"
    role: Role
    host: str = Field(min_length=1, max_length=255)
    pid: int = Field(ge=0)
    requested_index: int | None = Field(None, ge=0, le=1_000_000)


class JoinReply(Message):
    TYPE: ClassVar[str] = "join_reply"
    accepted: bool
    index: int | None = Field(None, ge=0)
    config_yaml: str = Field("", description="The run's resolved config, so remote workers need no file.")
    reason: str = ""
    retry_after_s: float | None = Field(
        None, ge=0, le=3600, description="Refused for now (other joins still starting up): ask again after this.")


class ActorInfo(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    role: Role
    index: int = Field(ge=0)
    host: str = ""
    pid: int = Field(0, ge=0)
    alive: bool = True
    env_steps: int = Field(0, ge=0)
    fitness: float | None = None
    restarts: int = Field(0, ge=0)
    lockstep_steps: int = Field(0, ge=0)
    lockstep_missed: int = Field(0, ge=0)
    lockstep_wait_s: float = Field(0.0, ge=0)
    last_heard_s: float | None = Field(None, ge=0, description="Learners: seconds since their latest status.")
    stalled: bool = Field(False, description="Alive but silent for longer than zenoh.stall_after_s.")
    disk_error: str | None = Field(None, max_length=DISK_ERROR_MAX, description="Learners: what they could not "
                                   "write lately (a full disk), from their latest status.")


class BanditInfo(BaseModel):
    """The DvD methods' bandit over lambda (pdo/algorithms/bandits.py state)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    algorithm: Literal["thompson", "ucb"]
    arms: list[float] = Field(default_factory=list)
    arm: int = Field(0, ge=0)
    weight: float = Field(0.0, ge=0, le=1, description="The current lambda.")
    updates: int = Field(0, ge=0)
    alpha: list[float] = Field(default_factory=list, description="Thompson: Beta posteriors' alpha per arm.")
    beta: list[float] = Field(default_factory=list, description="Thompson: Beta posteriors' beta per arm.")
    pulls: list[int] = Field(default_factory=list, description="UCB: updates per arm.")
    rewards: list[int] = Field(default_factory=list, description="UCB: rewards per arm.")


#: issue 25's diagnostic columns of metrics.csv: the lockstep hub's means over the steps since the last row
#: (bandit methods) or the last diversity phase's values (PDO)
DIAGNOSTICS = ("det", "logdet", "action_distance", "reward_grad_norm", "diversity_grad_norm")


class LockstepInfo(BaseModel):
    """The DvD methods' lockstep hub: steps so far and their waits."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    steps: int = Field(0, ge=0)
    rejected: int = Field(0, ge=0, description="Messages that did not fit (late, wrong shape).")
    mean_step_wait_s: float | None = Field(None, ge=0, description="Over the last 100 steps.")
    last_members: list[int] = Field(default_factory=list)
    last_answered: list[int] = Field(default_factory=list)


class ArchiveImageInfo(BaseModel):
    """The coordinator's latest archive picture: its PNG (relative to the run directory), round and TensorBoard step."""
    model_config = ConfigDict(extra="forbid", frozen=True)
    path: str = Field(min_length=1, max_length=256)
    round: int = Field(ge=0)
    env_steps: int = Field(ge=0)


class RunStatus(Message):
    TYPE: ClassVar[str] = "run_status"
    JSON: ClassVar[bool] = True
    run_id: str
    method: str = ""
    started_at: float
    elapsed_s: float = Field(ge=0)
    actors: list[ActorInfo] = Field(default_factory=list)
    bandit: BanditInfo | None = None
    lockstep: LockstepInfo | None = None
    misattributed: int = Field(0, ge=0, description="Per-learner messages (statuses, exploit reports, state "
                               "samples, submissions, lockstep) dropped because their body named another learner "
                               "than their key and login (pdo/wire/identity.py).")
    archive_image: ArchiveImageInfo | None = None


# ---------------------------------------------------------------- encode / decode

M = TypeVar("M", bound=Message)

def message_types() -> dict[str, type[Message]]:
    """Every registered message type by its wire name."""
    return dict(Message._registry)


def encode(message: Message) -> bytes:
    """Message -> frame bytes (``type`` and ``schema_version`` in the header)."""
    if not message.TYPE:
        raise TypeError(f"{type(message).__name__} is not a concrete message")
    return frame.write_frame({"type": message.TYPE, **message.model_dump(mode="python")})


def to_json(message: Message) -> str:
    """JSON form for replies any Zenoh client can read; only for messages without tensors."""
    if not message.JSON:
        raise TypeError(f"{message.TYPE} carries tensors and has no JSON form")
    return json.dumps({"type": message.TYPE, **message.model_dump(mode="json")})


def _validate(obj: Any, expected: type[M] | None) -> M:
    if not isinstance(obj, dict):
        raise ProtocolError(f"a PDO message is a map, got {type(obj).__name__}")
    type_name = obj.get("type")
    cls = Message._registry.get(type_name) if isinstance(type_name, str) else None
    if cls is None:
        raise ProtocolError(f"unknown message type {type_name!r}")
    if expected is not None and cls is not expected:
        raise ProtocolError(f"expected a {expected.TYPE} message, got {type_name}")
    version = obj.get("schema_version", SCHEMA_VERSION)
    if not isinstance(version, int) or version > SCHEMA_VERSION:
        raise ProtocolError(
            f"{type_name} has schema_version {version!r}; this build reads versions <= {SCHEMA_VERSION}"
        )
    fields = {k: v for k, v in obj.items() if k != "type"
              and not (version <= _REMOVED_FIELDS.get((type_name, k), 0))}
    try:
        return cls.model_validate(fields)
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(str(p) for p in e['loc']) or '(message)'}: {e['msg']}" for e in exc.errors()[:5]
        )
        raise ProtocolError(f"invalid {type_name} message: {problems}") from None


def decode(data: bytes, expected: type[M] | None = None, *, max_bytes: int = codec.MAX_MESSAGE_BYTES) -> M:
    """Frame bytes -> validated message, its tensors views into ``data``; anything else raises
    :class:`ProtocolError`; with ``expected``, so is one over its kind's cap (:data:`MESSAGE_BYTE_CAPS`)."""
    cap = MESSAGE_BYTE_CAPS.get(expected.TYPE) if expected is not None else None
    if cap is not None and isinstance(data, bytes | bytearray | memoryview) and len(data) > cap:
        raise ProtocolError(f"a {expected.TYPE} message of {len(data)} bytes exceeds the limit of {cap} for its kind")
    if isinstance(data, bytearray | memoryview):
        data = bytes(data)  # the views must not see the caller's later writes
    if not isinstance(data, bytes):
        raise ProtocolError(f"expected bytes, got {type(data).__name__}")
    if not frame.is_frame(data):
        raise ProtocolError(_unframed(data, max_bytes))
    try:
        try:
            obj = frame.read_frame(data, max_bytes=max_bytes, tensor=checked_tensor)
        except codec.CodecError:
            # a bad tensor: read again as plain parts, so that the refusal names the field (or the
            # frame's own fault further on, which the first read did not reach)
            obj = frame.read_frame(data, max_bytes=max_bytes)
    except frame.FrameError as exc:
        raise ProtocolError(str(exc)) from None
    return _validate(obj, expected)


def _unframed(data: bytes, max_bytes: int) -> str:
    """Why a payload that is not a frame is refused: an older build's message names its version."""
    try:
        obj = codec.unpack(data, max_bytes=max_bytes)
    except codec.CodecError as exc:
        return f"not a PDO frame ({exc})"
    if isinstance(obj, dict) and isinstance(obj.get("type"), str):
        version = obj.get("schema_version")
        return (f"{obj['type']} message of schema_version {version!r}, an unframed msgpack message of an "
                f"older build; this build reads framed messages, schema_version {FIRST_FRAMED_VERSION} to "
                f"{SCHEMA_VERSION}: run the same PDO version on every host")
    return "not a PDO frame (a msgpack value that is not a message)"


def from_json(text: str | bytes, expected: type[M] | None = None) -> M:
    """Inverse of :func:`to_json`."""
    try:
        obj = json.loads(text)
    except (ValueError, UnicodeDecodeError) as exc:
        raise ProtocolError(f"not valid JSON: {exc}") from None
    return _validate(obj, expected)


# the DvD lockstep's messages, registered with the others; at the end: they subclass Message above
from pdo.wire.protocol_lockstep import (  # noqa: E402, F401
    MAX_LOCKSTEP_ROWS,
    LockstepGrads,
    LockstepObs,
    LockstepOutputs,
    LockstepStates,
)
