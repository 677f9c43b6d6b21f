"""The rhythm of a population run, counted in rounds (pure: no transport, no clock).

The authors' public code (``pdo/server.py``) works in *rounds*: before training and then every
``eval_interval`` policy iterations all M learners are evaluated, and once the archive holds at least M agents and the
learners are past ``start_steps``, that same round replaces the worst learner of the round by a
uniform archive sample and runs one diversity phase. Here the learners never wait for each
other: a round is reached when every learner has reported a new evaluation since the last
round (for a fixed population: round k when the slowest learner reports its k-th evaluation).
A learner at its budget reports no more and no longer holds rounds back.

Per round after the start (both conditions hold at the round):
* exploitation, every ``exploitation.every_rounds`` rounds, or, when ``interval_steps`` is set,
  at the first round at least that many env steps after the previous one (the first at the
  start); the learner replaced is the one whose latest evaluation is lowest among those still
  training (not yet evaluated counts as lowest; ties: lowest index);
* a diversity phase, every ``diversity.every_rounds`` rounds.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pdo.config import RunConfig
from pdo.config.methods import method_row
from pdo.wire.protocol import SelectRequest


@dataclass(frozen=True)
class LearnerReport:
    """What the coordinator knows of one learner: its latest status."""

    evaluations: int  # evaluations so far (the one before training, then one per eval_interval iterations)
    env_steps: int
    fitness: float | None  # its latest evaluation
    finished: bool = False  # at its budget: evaluates no more


@dataclass(frozen=True)
class Round:
    """One reached round and what it triggers."""

    number: int  # 1, 2, ...
    env_steps: int  # the slowest training learner's env steps when the round was reached
    archive_size: int  # elites in the archive then
    started: bool  # past the start: archive >= M agents and env_steps >= start_steps
    exploit: int | None  # the learner to replace, or None
    diversify: bool  # a diversity phase is due


@dataclass
class RoundSchedule:
    config: RunConfig
    population: int
    rounds: list[Round] = field(default_factory=list)
    _marks: dict[int, int] = field(default_factory=dict)  # evaluations of each learner at the last round
    _started_rounds: int = 0  # rounds since (and including) the start
    _last_exploit_steps: int | None = None

    @property
    def number(self) -> int:
        return len(self.rounds)

    @property
    def exploitations(self) -> int:
        return sum(r.exploit is not None for r in self.rounds)

    @property
    def phases_due(self) -> int:
        return sum(r.diversify for r in self.rounds)

    def _training(self, reports: dict[int, LearnerReport]) -> list[int] | None:
        """The learners still training, or None while some learner has not reported yet."""
        if any(i not in reports for i in range(self.population)):
            return None
        return [i for i in range(self.population) if not reports[i].finished]

    def reached(self, reports: dict[int, LearnerReport]) -> bool:
        """Whether these reports complete a round: every learner still training has a new evaluation."""
        training = self._training(reports)
        return bool(training) and all(reports[i].evaluations > self._marks.get(i, 0) for i in training)

    def observe(self, reports: dict[int, LearnerReport], archive_size: int) -> Round | None:
        """The round reached with these reports, or None (at most one round per call)."""
        if not self.reached(reports):
            return None
        training = self._training(reports)
        self._marks = {i: reports[i].evaluations for i in range(self.population)}
        steps = min(reports[i].env_steps for i in training)
        started = archive_size >= self.population and steps >= self.config.exploitation.start_steps
        exploit, diversify = None, False
        if started:
            self._started_rounds += 1
            if self._exploitation_due(steps):
                exploit = min(training, key=lambda i: (_score(reports[i].fitness), i))
                self._last_exploit_steps = steps
            diversity = self.config.diversity
            diversify = diversity.enabled and (self._started_rounds - 1) % diversity.every_rounds == 0
        found = Round(self.number + 1, steps, archive_size, started, exploit, diversify)
        self.rounds.append(found)
        return found

    def _exploitation_due(self, steps: int) -> bool:
        config = self.config.exploitation
        if not config.enabled:
            return False
        if config.interval_steps is not None:
            return self._last_exploit_steps is None or steps - self._last_exploit_steps >= config.interval_steps
        return (self._started_rounds - 1) % config.every_rounds == 0

    def restore(self, rounds: list[Round]) -> None:
        """Go on after ``rounds`` (a resumed run): round k was every learner's k-th evaluation."""
        self.rounds = list(rounds)
        self._marks = {i: len(rounds) for i in range(self.population)}
        self._started_rounds = sum(r.started for r in rounds)
        exploited = [r.env_steps for r in rounds if r.exploit is not None]
        self._last_exploit_steps = exploited[-1] if exploited else None

    def grow(self, population: int) -> None:
        """A learner joined beyond M: rounds wait for it from now on."""
        self.population = population


@dataclass(frozen=True)
class ExploitPlan:
    """A round's exploitation: which elites to ask the archive for, and the learners that load them, one each."""

    select: SelectRequest
    targets: tuple[int, ...]
    reason: str


def exploit_plan(config: RunConfig, population: int, worst: int) -> ExploitPlan:
    """From which elites, into which learners. EDO-CS loads the fittest elite of each of M k-means
    clusters (over the descriptors) into the M learners, one each; the other methods replace the
    round's worst learner by a uniform archive sample, or by one of the bests of M clusters
    (``exploitation.selection: clustered``)."""
    if method_row(config.method).exploit_all:
        return ExploitPlan(SelectRequest(mode="clustered", k=population, clusters=population, parts="info"),
                           tuple(range(population)), "the fittest of a cluster (EDO-CS)")
    if config.exploitation.selection == "clustered":
        select = SelectRequest(mode="clustered", k=1, clusters=population, parts="info")
    else:
        select = SelectRequest(mode="sample", k=1, parts="info")
    return ExploitPlan(select, (worst,), "worst latest evaluation of the round")


def _score(value: float | None) -> float:
    return float("-inf") if value is None else value
