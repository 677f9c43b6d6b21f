"""Typed configuration of a whole run: one pydantic model per component, composed into RunConfig.

Every model forbids unknown keys, every field has a description and a range, and cross-field
rules say what they expect. Files are YAML or TOML (see :mod:`pdo.config.loader`); defaults
follow the paper's MuJoCo settings and the authors' public code.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from pdo.config.methods import METHODS, method_row

Method = Literal["ppo", "ppg", "pbt", "pdo", "dvd", "dse_ucb", "edo_cs", "ddes"]  # pdo/config/methods.py's rows
#: methods that train one learner alone; the rest are population-based (pdo/config/methods.py).
SINGLE_LEARNER_METHODS = tuple(name for name, row in METHODS.items() if not row.population)
#: methods that add lambda * det(K) to the reward objective, lambda picked by a bandit (pdo/config/methods.py).
BANDIT_METHODS = tuple(name for name, row in METHODS.items() if row.lockstep)

_ENDPOINT = re.compile(r"^(tcp|udp|tls|quic|ws|unixsock-stream)/\S+$")
_RUN_ID = re.compile(r"^[A-Za-z0-9_.-]+$")
_MODULE = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$", re.ASCII)
_REFERENCE = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*$", re.ASCII)


class StrictModel(BaseModel):
    """Base: unknown keys are errors, assignments are validated too."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True)


class EnvConfig(StrictModel):
    id: str = Field("Hopper-v5", min_length=1, description="Gymnasium id, e.g. Hopper-v5 or pdo/Dogfight-v0.")
    kwargs: dict[str, Any] = Field(default_factory=dict, description="Keyword arguments for gymnasium.make.")
    eval_kwargs: dict[str, Any] = Field(
        default_factory=dict,
        description="Overrides of kwargs for evaluation envs (the dogfight evaluates with reward_mode: eval).",
    )
    num_envs: int = Field(16, ge=1, le=1024, description="Training env copies per learner (vectorised).")
    eval_episodes: int = Field(10, ge=1, description="Episodes per evaluation (deterministic actions).")
    descriptor: str | None = Field(
        None, min_length=1, description="Behaviour descriptor: a name registered with "
        "pdo.envs.descriptors.register_descriptor (built in: mean_action, humanoid_com_x_length, "
        "dogfight_elevator_roll), or module:function (e.g. mypkg.descriptors:my_bd, imported; EpisodeRecord -> "
        "np.ndarray); None: no descriptor.")
    packages: list[str] = Field(
        default_factory=list, description="Modules every process (coordinator, each worker, pdo worker on other "
        "hosts) imports before gymnasium.make, as rl-zoo's --gym-packages: their import registers your envs "
        "(gymnasium.register) and descriptors (register_descriptor). Each host must be able to import them "
        "(installed, or on PYTHONPATH); pdo run refuses one that does not import before starting anything.")

    @field_validator("packages")
    @classmethod
    def _module_names(cls, packages: list[str]) -> list[str]:
        for name in packages:
            if not _MODULE.match(name):
                raise ValueError(f"{name!r} is not a module name (dotted Python identifiers, e.g. mypkg.envs)")
        return packages

    @field_validator("descriptor")
    @classmethod
    def _descriptor_reference(cls, descriptor: str | None) -> str | None:
        # only the form: importing user code is pdo.config.user_packages' job, not a config validator's
        if descriptor is not None and ":" in descriptor and not _REFERENCE.match(descriptor):
            raise ValueError(f"{descriptor!r} is neither a registered name nor module:function "
                             "(e.g. mypkg.descriptors:my_bd)")
        return descriptor


class PPOConfig(StrictModel):
    num_steps: int = Field(128, ge=1, description="Steps per env per rollout (batch = num_envs * num_steps).")
    learning_rate: float = Field(3e-4, gt=0, le=1, description="Adam learning rate.")
    anneal_lr: bool = Field(True, description="Linearly anneal the learning rate to 0 over the budget.")
    gamma: float = Field(0.99, ge=0, le=1, description="Discount factor.")
    gae_lambda: float = Field(0.95, ge=0, le=1, description="GAE lambda.")
    minibatch_size: int = Field(64, ge=1, description="Samples per gradient step.")
    update_epochs: int = Field(10, ge=1, description="Epochs over each rollout batch.")
    clip_coef: float = Field(0.2, gt=0, description="PPO ratio clipping epsilon.")
    clip_vloss: bool = Field(True, description="Clip the value loss as in the PPO reference code.")
    ent_coef: float = Field(0.0, ge=0, description="Entropy bonus coefficient.")
    vf_coef: float = Field(0.5, ge=0, description="Value loss coefficient.")
    max_grad_norm: float = Field(0.5, gt=0, description="Gradient-norm clip.")
    clip_grad_per_network: bool = Field(
        False, description="Clip the policy's and the value net's gradients each to max_grad_norm (the authors' "
        "pbrl) instead of one global norm (CleanRL); with unscaled rewards the value gradient would otherwise "
        "take the whole global norm.")
    weight_decay: float = Field(0.0, ge=0, description="Adam weight decay (the authors' pbrl: 0, its default, which "
                                "neither of their configs changes).")
    adam_eps: float = Field(
        1e-5, gt=0, le=1e-2, description="Adam's epsilon, of the learner's optimiser and of PPG's auxiliary one. 1e-5: "
        "CleanRL's and Stable-Baselines3's PPO (our learner's reference); the authors' pbrl leaves torch's 1e-8, "
        "which configs/mujoco/_base.yaml follows. On small gradients the larger epsilon shortens steps "
        "(docs/implementation_details.md, 'Adam epsilon').")
    norm_adv: bool = Field(True, description="Normalise advantages per minibatch.")
    target_kl: float | None = Field(None, gt=0, description="Stop the epoch loop early above this KL.")
    normalize_obs: bool = Field(True, description="Running mean/std observation normalisation.")
    normalize_reward: bool = Field(True, description="Scale rewards by the running std of the return.")
    obs_clip: float = Field(10.0, gt=0, description="Clip normalised observations to +-obs_clip.")
    reward_clip: float = Field(10.0, gt=0, description="Clip scaled rewards to +-reward_clip.")
    hidden_sizes: list[int] = Field([64, 64], min_length=1, description="MLP hidden layer widths.")
    activation: Literal["tanh", "relu"] = Field("tanh", description="Hidden activation.")
    init_log_std: float = Field(0.0, ge=-10, le=5, description="Initial state-independent log std.")
    max_log_std: float | None = Field(
        None, ge=-10, le=5, description="Upper bound of the log std (None: unbounded). On [-1, 1] actions a std "
        "above 1 is clipped noise; the entropy bonus under normalised advantages drives it there (docs/dogfight.md). "
        "Applied as a projection: the parameter is clamped in place after every optimiser step (and on a loaded "
        "state), not in the forward pass, where a clamp zeroes its gradient above the bound and froze the noise "
        "there; so the log std can always move down again.")
    max_log_std_final: float | None = Field(
        None, ge=-10, le=5, description="None: max_log_std holds for the whole run. A number: the bound falls "
        "(or rises) linearly from max_log_std to this value over max_log_std_anneal_steps env steps, then stays, "
        "projected as max_log_std is, so the log std still trains below it: an exploration schedule (issue 24).")
    max_log_std_anneal_steps: int | None = Field(
        None, ge=1, description="Env steps over which the bound moves to max_log_std_final (None: the budget).")
    state_std_range: float | None = Field(
        None, gt=0, le=5, description="None: the log std is one parameter per action dimension (the paper's PPO). "
        "A number c: each state adds c * tanh(head(features)) to it, a linear head on the policy trunk that starts "
        "at zero (so training starts from the same noise), letting the noise be wide in some states and narrow in "
        "others; max_log_std then bounds the shared part, the total at most c above it (issue 24).")
    compile: bool = Field(
        False, description="Compile the minibatch loss and its backward with torch.compile (inductor; needs a C++ "
        "compiler, falls back to eager with a warning without one). On CPU it cuts a small network's update by "
        "about a third (Hopper, docs/benchmarks.md); the first update of a process compiles for 30-60 s (cached "
        "on disk for later processes). Agrees with eager to float rounding, not bit for bit.")

    @model_validator(mode="after")
    def _check_bound_schedule(self) -> PPOConfig:
        if self.max_log_std_final is not None and self.max_log_std is None:
            raise ValueError("learner.ppo.max_log_std_final needs max_log_std, the bound it starts from")
        return self

    @field_validator("hidden_sizes")
    @classmethod
    def _positive_widths(cls, widths: list[int]) -> list[int]:
        if any(w < 1 for w in widths):
            raise ValueError("every hidden layer width must be >= 1")
        return widths


class PPGConfig(StrictModel):
    """Phasic Policy Gradient (Cobbe et al. 2021); defaults from the authors' MuJoCo config."""

    n_pi: int = Field(10, ge=1, description="Policy iterations between auxiliary phases.")
    epoch_pi: int = Field(4, ge=1, description="Policy epochs per iteration.")
    epoch_vf: int = Field(4, ge=1, description="Value epochs per iteration.")
    epoch_aux: int = Field(6, ge=1, description="Auxiliary-phase epochs.")
    beta_clone: float = Field(1.0, ge=0, description="Behaviour-cloning weight in the auxiliary loss.")
    aux_minibatch_size: int = Field(256, ge=1, description="Samples per auxiliary gradient step.")
    aux_learning_rate: float = Field(3e-4, gt=0, le=1, description="Adam learning rate, auxiliary phase.")


class DDESConfig(StrictModel):
    """DDES (Hong et al. 2018): the policy loss gains -alpha E_{pi' in Pi'}[D(pi, pi')] over recent policies."""

    base: Literal["ppo", "ppg"] = Field(
        "ppo", description="The learner the term is added to: PPO's minibatch loss, or PPG's policy phase (its "
        "value and auxiliary phases unchanged; learner.ppg applies). The MuJoCo configs use ppg, the paper's "
        "'PPG for all parallel learners'.")
    buffer_size: int = Field(5, ge=1, le=100, description="Prior policies kept (Pi'), oldest evicted first.")
    refresh_interval: int = Field(1, ge=1, description="Policy iterations between copies into the buffer.")
    distance: Literal["kl", "reverse_kl", "mse"] = Field("kl", description="D(pi, pi') on the minibatch states.")
    alpha_mode: Literal["distance", "proactive", "reactive"] = Field(
        "distance", description="Distance-based alpha (one, adapted against delta) or performance-based (one per "
        "prior from the priors' returns: proactive in [-1, 1], reactive in [0, 1]).")
    initial_alpha: float = Field(0.1, gt=0, le=100, description="Distance-based: the starting alpha.")
    delta: float = Field(0.05, ge=0, description="Distance-based: the distance alpha is adapted towards.")
    grow: float = Field(1.01, gt=1, le=10, description="Distance-based: alpha *= grow when D <= delta.")
    shrink: float = Field(0.99, gt=0, lt=1, description="Distance-based: alpha *= shrink when D > delta.")
    max_alpha: float | None = Field(None, gt=0, description="Distance-based: a cap on alpha (null: none).")


class LearnerConfig(StrictModel):
    algo: Literal["ppo", "ppg", "ddes"] = Field("ppo", description="Base on-policy algorithm of every learner "
                                                "(ddes: learner.ddes.base, PPO or PPG, plus the DDES distance term).")
    ppo: PPOConfig = Field(default_factory=PPOConfig, description="PPO hyperparameters (PPG uses them too).")
    ppg: PPGConfig = Field(default_factory=PPGConfig, description="PPG-only hyperparameters.")
    ddes: DDESConfig = Field(default_factory=DDESConfig, description="DDES-only hyperparameters.")
    eval_interval: int = Field(10, ge=1, description="Policy iterations between evaluations/submissions.")
    torch_threads: int = Field(1, ge=1, description="torch.set_num_threads in worker processes.")

    @property
    def phasic(self) -> bool:
        """A PPG learner (plain or under DDES): its policy has the auxiliary value head, its state two Adams."""
        return self.algo == "ppg" or (self.algo == "ddes" and self.ddes.base == "ppg")


class ArchiveQueriesConfig(StrictModel):
    """How the archive shares its serving thread between askers (pdo/wire/fair_queue.py; issue 29: one
    learner's 100 selects of 64 full states held the next submission's acknowledgement for 12.8 s).
    Each asker is the sender its key names (learner i, the diversifier, the coordinator; the bare keys
    of tools and the viewer share one anonymous queue), which the run's ACL ties to its login."""

    per_asker: int = Field(
        8, ge=1, le=4096, description="Queries (selects, elite fetches, listings) one asker may have queued; one "
        "more is answered at once with an error ('busy: ...') and costs nothing. A role asks one at a time.")
    poll_queries: int = Field(
        16, ge=1, le=65536, description="Single queries answered per turn of the serving loop at most, the askers "
        "in turn; submissions are answered first in every turn, so one that arrives during a flood waits about "
        "one turn.")
    poll_budget_s: float = Field(
        0.05, gt=0, le=60, description="Seconds of single queries per turn: past it (or once a submission "
        "waits) the turn ends; at least one query is answered per turn, so queries always move.")
    max_age_s: float = Field(
        30.0, gt=0, le=3600, description="A query queued longer than this is finished uncomputed (counted in "
        "archive_stats.num_queries_expired): its asker has given up. The roles ask with a 30 s timeout.")
    select_states: int = Field(
        1024, ge=1, le=10_000_000, description="Elite states (full or policy part) each identity may be handed "
        "per select_window_s, by selects and elite fetches (a token bucket; parts: info costs nothing); over it "
        "a query is answered at once with an error ('over budget: ...'). Legit use stays far below: a learner "
        "asks k = 1 about once a round, the diversifier M (at most 2 M) once a phase; it must be >= 2 * "
        "population. The bare keys of tools and the viewer (pdo archive export) are not budgeted.")
    select_window_s: float = Field(10.0, gt=0, le=86400, description="The window select_states refills over.")
    states_per_select: int = Field(
        32, ge=1, le=1_000_000, description="Elite states one select may hand out to an identity: a single select "
        "of 256 full states held the serving thread for seconds. Must be >= 2 * population (the diversifier's ask).")


class ArchiveBounds(StrictModel):
    """What the archive admits: a submission outside these bounds is refused with a reason, so no
    finite but absurd value (fitness 1.7e308) can poison the statistics or the journal; and how much
    of its serving thread each asker may take (``queries``)."""

    fitness_bounds: tuple[float, float] = Field(
        (-1e9, 1e9), description="(low, high): a fitness outside is refused; per task, e.g. the dogfight's "
        "(-2001, 1001).")
    descriptor_bound: float = Field(1e6, gt=0, description="A descriptor value with |value| above it is refused.")
    queries: ArchiveQueriesConfig = Field(
        default_factory=ArchiveQueriesConfig, description="Per-asker queues, the serving loop's budget per "
        "turn, the age past which a query is dropped, and each identity's budget of elite states.")

    @field_validator("fitness_bounds")
    @classmethod
    def _finite_bounds(cls, bounds: tuple[float, float]) -> tuple[float, float]:
        low, high = bounds
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise ValueError(f"fitness_bounds: need finite low < high, got {bounds}")
        if max(abs(low), abs(high)) > 1e15:
            raise ValueError("fitness_bounds: at most 1e15 in magnitude, so that sums over an archive stay exact")
        return bounds

    @field_validator("descriptor_bound")
    @classmethod
    def _finite_descriptor_bound(cls, bound: float) -> float:
        if not math.isfinite(bound):
            raise ValueError("descriptor_bound must be finite")
        return bound


class GridArchiveConfig(ArchiveBounds):
    kind: Literal["grid"] = "grid"
    dims: list[int] = Field(..., min_length=1, description="Cells per descriptor dimension.")
    ranges: list[tuple[float, float]] = Field(..., min_length=1, description="(low, high) per dimension.")
    qd_offset: float = Field(0.0, description="Subtracted from every fitness in the QD-score.")

    @model_validator(mode="after")
    def _check_shape(self) -> GridArchiveConfig:
        if any(d < 1 for d in self.dims):
            raise ValueError("dims: every dimension needs at least one cell")
        if len(self.dims) != len(self.ranges):
            raise ValueError(f"dims has {len(self.dims)} entries but ranges has {len(self.ranges)}")
        for i, (low, high) in enumerate(self.ranges):
            if not np.isfinite([low, high]).all() or low >= high:
                raise ValueError(f"ranges[{i}]: need finite low < high, got ({low}, {high})")
        return self


class PriorityArchiveConfig(ArchiveBounds):
    kind: Literal["priority"] = "priority"
    capacity: int = Field(10, ge=1, description="Agents kept: the best by fitness.")
    qd_offset: float = Field(0.0, description="Subtracted from every fitness in the QD-score.")


ArchiveConfig = Annotated[GridArchiveConfig | PriorityArchiveConfig, Field(discriminator="kind")]


class DiversityConfig(StrictModel):
    enabled: bool = Field(True, description="Run the auxiliary (diversity) phase.")
    kernel: Literal["w2", "jsd"] = Field("w2", description="w2: Gaussian actions; jsd: discrete actions.")
    include_std: bool = Field(True, description="Include the std term of the 2-Wasserstein distance.")
    normalization: Literal["pooled", "per_state"] = Field(
        "pooled", description="Variance normaliser of the w2 kernel. per_state: the authors' code (pdo/dse.py, "
        "DSE.wd2), the variance across the M policies at each state (scale-free there); the PDO, DvD, DSE-UCB "
        "and EDO-CS method configs set it (configs/methods/, issue 25), because under pooled the bandit "
        "methods' joint term is 5e-8 to 2e-2 of PPO's gradient, below the floor of docs/methods/dvd.md "
        "('Gradient ratio') until the policies are far apart. pooled: per action dim, the variance of the "
        "means over all policies and states plus the mean action variance; its log det tells copies from "
        "separated populations, but its det sits near the bound (~5e-8 at M = 5). It stays the default so "
        "that configs naming no method file (the smoke configs, pdo demo's embedded one) and the tests written "
        "against them run as before; it is the ablation's '-pooled-logdet' arm. See "
        "docs/implementation_details.md ('Variance normalisation')."
    )
    beta: float = Field(0.99, gt=0, lt=1, description="Smoothing of the surrogate det(beta K + (1-beta) I).")
    objective: Literal["det", "logdet"] = Field(
        "logdet", description="What the diversity phase maximises: det(beta K + (1-beta) I), the paper's J_D and "
        "the authors' code ((-det).backward() in pdo/server.py), which configs/methods/pdo.yaml uses with "
        "per_state (issue 25); or its log (same maximisers, gradient not scaled by det), the pair of pooled: "
        "there det sits near its bound, ~5e-8 at M = 5, where Adam's epsilon stalls det's steps (measured, "
        "docs/implementation_details.md, 'Objective'). The default goes with the default pooled. The bandit "
        "methods' joint term is always det."
    )
    learning_rate: float = Field(3e-4, gt=0, le=1, description="Adam learning rate of the diversity phase.")
    epochs: int = Field(5, ge=1, description="Gradient steps per auxiliary phase.")
    states_per_batch: int = Field(256, ge=1, description="States sampled from the learners per step.")
    selection: Literal["top", "clustered"] | None = Field(
        None, description="How the M agents are chosen: top M by fitness, or the fittest of each of M k-means "
        "clusters over the descriptors; None: clustered for a grid archive, top for a priority one (the public "
        "code's choice; see RunConfig.diversity_selection).")
    state_buffer_size: int = Field(8192, ge=1, description="Recent learner states kept for sampling.")
    every_rounds: int = Field(1, ge=1, description="One diversity phase every this many rounds after the start "
                              "(public code: every round; see coordinator/rounds.py).")


class ExploitationConfig(StrictModel):
    enabled: bool = Field(True, description="Periodically replace the worst learner by an archive agent.")
    start_steps: int = Field(
        0, ge=0, description="The start of exploitation and of the diversity phases: the first round in which "
        "every training learner has passed this many env steps (and the archive holds M agents); the paper's "
        "'after 6e5 steps', the public code's start_exploit_timestep.")
    every_rounds: int = Field(1, ge=1, description="Exploit once every this many rounds after the start "
                              "(public code: every round).")
    interval_steps: int | None = Field(
        None, ge=1, description="Instead of every_rounds: exploit at the first round at least this many env steps "
        "after the previous exploitation (the first at the start); null: by rounds.")
    selection: Literal["uniform", "clustered"] = Field(
        "uniform", description="How the replacing agent is drawn: uniformly (paper) or clustered (EDO-CS)."
    )


class BanditConfig(StrictModel):
    """Picks the DvD trade-off lambda per iteration (DvD: Thompson, DSE-UCB / EDO-CS: UCB)."""

    algorithm: Literal["thompson", "ucb"] = Field("thompson", description="Bandit over the arms.")
    arms: list[float] = Field([0.0, 0.5], min_length=1, description="Candidate lambda values in [0, 1].")
    ucb_c: float = Field(1.0, gt=0, le=100, description="UCB: the factor c of the exploration bonus, mean reward "
                         "+ c sqrt(2 ln n / n_arm); 1 is the authors' dse/bandit.py.")

    @field_validator("arms")
    @classmethod
    def _arms_in_unit_interval(cls, arms: list[float]) -> list[float]:
        if any(not 0.0 <= a <= 1.0 for a in arms):
            raise ValueError("every arm (lambda) must lie in [0, 1]")
        return arms


class LockstepConfig(StrictModel):
    """The DvD methods' minibatch lockstep (pdo/algorithms/lockstep.py): the hub's sample and its waits."""

    sample_size: int = Field(256, ge=2, le=65536, description="Shared states per step, drawn with replacement "
                             "from the members' raw minibatch observations (the authors' DSE sample size).")
    gather_timeout_s: float = Field(30.0, gt=0, le=3600, description="How long the hub waits for every expected "
                                    "learner at each exchange before it goes on with those present.")
    stale_s: float = Field(60.0, gt=0, le=86400, description="A learner not heard from for this long is no "
                           "longer waited for (until it sends again).")


class BudgetConfig(StrictModel):
    env_steps_per_learner: int = Field(1_000_000, ge=1, description="Training env steps of each learner.")
    wall_time_s: float | None = Field(None, gt=0, description="Optional wall-clock limit of the run.")


class LoggingConfig(StrictModel):
    output_dir: Path = Field(Path("runs"), description="Parent of the run directory.")
    tensorboard: bool = Field(True, description="Write TensorBoard scalars.")
    progress: bool = Field(True, description="Show a rich progress display.")
    snapshot_interval_s: float = Field(60.0, gt=0, description="Seconds between archive snapshots.")
    min_free_disk_mb: float = Field(1024.0, ge=0, description="The start warns when the run directory's disk "
                                    "has less free space than this.")


class MessageCaps(StrictModel):
    """The most bytes one message of each kind may take, checked before it is parsed (issue 29, item 3).
    An agent's size is bounded by the run's layout instead (``AgentSchema.check_state``)."""

    small_mib: float = Field(1.0, gt=0, le=1024, description="Statuses, commands, reports, joins, select "
                             "requests and submit replies.")
    state_sample_mib: float = Field(64.0, gt=0, le=1024, description="A learner's sample of rollout states "
                                    "(diversity.states_per_batch x the observation width x 4 bytes, and more).")
    lockstep_mib: float = Field(256.0, gt=0, le=1024, description="The DvD lockstep's observations and outputs.")


class ZenohConfig(StrictModel):
    listen: list[str] = Field(
        ["tcp/127.0.0.1:7447"], description="Endpoints the coordinator's router listens on."
    )
    connect: list[str] = Field(default_factory=list, description="Router endpoints a worker connects to.")
    multicast_scouting: bool = Field(False, description="Zenoh multicast scouting (off: explicit endpoints).")
    lease_ms: int = Field(2500, ge=100, description="Transport lease: how fast a hung peer is noticed.")
    coordinator_timeout_s: float | None = Field(
        5.0, gt=0, description="A worker whose run has had no live coordinator this long stops (saving its "
        "state), so no worker outlives a crashed coordinator and a quick --resume finds the budget where the "
        "coordinator left it (issue 29: at 60 s the learners trained on); null: never."
    )
    join_hold_s: float = Field(
        20.0, gt=0, le=600, description="How long an index handed out to a joining worker stays reserved "
        "before its liveliness token appears (a worker's token appears within seconds of its join).")
    joins_per_host: int = Field(
        2, ge=1, description="Joins from one host (as its request names it) still starting up at a time.")
    joins_pending_max: int = Field(
        8, ge=1, description="Joins still starting up at a time in the run; more wait (pdo worker retries).")
    stall_after_s: float = Field(
        300.0, gt=0, description="pdo status flags a learner whose last status is older than this as stalled "
        "(alive, but not progressing: SIGSTOPped, hung); a learner reports after every policy iteration.")
    message_caps: MessageCaps = Field(default_factory=MessageCaps)
    config_file: Path | None = Field(
        None, description="A Zenoh JSON5 config (e.g. deploy/zenoh/*.json5 for TLS); the fields above override it."
    )
    access_control: bool = Field(
        True, description="The router lets each role use only its own keys (an ACL derived from the wiring, "
        "docs/security.md). Without config_file the coordinator writes per-run credentials to "
        "RUN_DIR/access/ (0600) for its workers and `pdo status --run-dir`; with one, roles are told apart by "
        "their TLS certificates' common names (deploy/make-certs.sh). Off: any client of the router may do "
        "anything (e.g. your own config_file's ACL, or workers joining from other hosts over plain TCP)."
    )

    @field_validator("listen", "connect")
    @classmethod
    def _endpoints(cls, endpoints: list[str]) -> list[str]:
        for endpoint in endpoints:
            if not _ENDPOINT.match(endpoint):
                raise ValueError(f"{endpoint!r} is not a Zenoh endpoint like tcp/127.0.0.1:7447")
        return endpoints


class RunConfig(StrictModel):
    """One experiment: method, population, env, learner, archive, diversity phase and plumbing."""

    run_id: str = Field("default", min_length=1, max_length=64, description="Zenoh key prefix of the run.")
    seed: int = Field(0, ge=0, description="Root seed; every process derives its own (seed_for).")
    method: Method = Field("pdo", description="Algorithm: pdo or a baseline.")
    population: int = Field(5, ge=1, le=256, description="Number of reward learners M.")
    max_population: int = Field(64, ge=1, le=256, description="The most learners a run accepts, joiners "
                                "(pdo worker) included; a join beyond it is refused.")
    env: EnvConfig = Field(default_factory=EnvConfig,
        description="The task: Gymnasium id, vector size, evaluation, behaviour descriptor.")
    learner: LearnerConfig = Field(default_factory=LearnerConfig,
        description="The reward learners: PPO or PPG and their hyperparameters.")
    archive: ArchiveConfig = Field(default_factory=PriorityArchiveConfig,
        description="MAP-Elites grid or fitness priority queue, and the QD-score offset.")
    diversity: DiversityConfig = Field(default_factory=DiversityConfig,
        description="The diversity phase: kernel, beta, objective, epochs, states.")
    exploitation: ExploitationConfig = Field(default_factory=ExploitationConfig,
        description="When the worst learner is replaced by an archive agent, and which.")
    bandit: BanditConfig = Field(default_factory=BanditConfig,
        description="The DvD / DSE-UCB bandit over the diversity weight (baselines).")
    lockstep: LockstepConfig = Field(default_factory=LockstepConfig,
        description="The DvD methods' lockstep: shared states per step and the hub's waits.")
    budget: BudgetConfig = Field(default_factory=BudgetConfig,
        description="Env steps per learner and an optional wall-time limit.")
    logging: LoggingConfig = Field(default_factory=LoggingConfig,
        description="Run directory, TensorBoard, progress display, snapshots.")
    zenoh: ZenohConfig = Field(default_factory=ZenohConfig,
        description="Router endpoints, scouting, lease, TLS file (processes mode).")

    @field_validator("run_id")
    @classmethod
    def _run_id_is_a_key_chunk(cls, run_id: str) -> str:
        if not _RUN_ID.match(run_id) or set(run_id) == {"."}:
            raise ValueError("run_id may only hold letters, digits, '_', '-' and '.', and not only dots "
                             "(a Zenoh key chunk and a directory name)")
        return run_id

    @property
    def rollout_batch_size(self) -> int:
        """Transitions per policy iteration of one learner."""
        return self.env.num_envs * self.learner.ppo.num_steps

    @model_validator(mode="after")
    def _cross_field_rules(self) -> RunConfig:
        row = method_row(self.method)
        if not row.population:
            if self.population != 1:
                raise ValueError(f"method {self.method} trains one learner: set population: 1")
            if self.learner.algo != row.learner:
                raise ValueError(f"method {self.method} needs learner.algo: {row.learner}")
        if (row.learner == "ddes") != (self.learner.algo == "ddes"):
            raise ValueError("method ddes and learner.algo: ddes go together")
        if row.diversity_enabled is not None and self.diversity.enabled != row.diversity_enabled[0]:
            wanted, why = row.diversity_enabled
            raise ValueError(f"method {self.method} needs diversity.enabled: {str(wanted).lower()} ({why})")
        if self.max_population < self.population:
            raise ValueError(f"max_population ({self.max_population}) is below population ({self.population})")
        if self.archive.queries.states_per_select < 2 * self.population:
            raise ValueError(f"archive.queries.states_per_select ({self.archive.queries.states_per_select}) is below "
                             f"2 * population ({2 * self.population}), the diversifier's largest select")
        if self.archive.queries.select_states < 2 * self.population:
            raise ValueError(f"archive.queries.select_states ({self.archive.queries.select_states}) is below 2 * "
                             f"population ({2 * self.population}): the diversifier's largest select")
        if (row.lockstep or row.diversity_phase) and self.population < 2:  # a joint term, a phase: over M >= 2
            raise ValueError(f"method {self.method} trains a population jointly: set population >= 2")
        ex = self.exploitation
        if ex.interval_steps is not None and ex.every_rounds != 1:
            raise ValueError("exploitation: set every_rounds or interval_steps, not both")
        if "clustered" in (self.diversity_selection, ex.selection) and self.env.descriptor is None:
            raise ValueError("clustered selection clusters behaviour descriptors: set env.descriptor")
        if self.learner.ppo.minibatch_size > self.rollout_batch_size:
            raise ValueError(
                f"learner.ppo.minibatch_size ({self.learner.ppo.minibatch_size}) exceeds the rollout batch "
                f"env.num_envs * learner.ppo.num_steps = {self.rollout_batch_size}"
            )
        return self

    @property
    def diversity_selection(self) -> Literal["top", "clustered"]:
        """How the diversity phase picks its M agents: as configured, else by archive kind."""
        if self.diversity.selection is not None:
            return self.diversity.selection
        return "clustered" if isinstance(self.archive, GridArchiveConfig) else "top"

    def seed_for(self, role: str, index: int = 0) -> int:
        """A 32-bit seed for one process, derived from the run seed, the role and its index."""
        role_code = int.from_bytes(role.encode()[:8].ljust(8, b"\0"), "little")
        return int(np.random.SeedSequence([self.seed, role_code, index]).generate_state(1)[0])
