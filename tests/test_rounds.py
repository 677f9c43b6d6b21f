"""The round rhythm (coordinator/rounds.py) over scripted sequences of learner reports."""

import pytest

from pdo.config import RunConfig
from pdo.coordinator.rounds import LearnerReport, RoundSchedule, exploit_plan
from pdo.diversifier.schedule import PhaseLedger

STEPS_PER_EVAL = 1000


def _config(**overrides) -> RunConfig:
    exploitation = {"start_steps": 3000, **overrides.pop("exploitation", {})}
    return RunConfig(method="pdo", population=3, exploitation=exploitation, **overrides)


def _report(evaluations: int, fitness: float | None, finished: bool = False) -> LearnerReport:
    return LearnerReport(evaluations, evaluations * STEPS_PER_EVAL, fitness, finished)


def _public_code_counts(rounds: int, start_round: int) -> tuple[int, int]:
    """The public code (pdo/server.py): every round from the start on, one exploitation and one phase."""
    due = max(0, rounds - start_round + 1)
    return due, due


def test_lockstep_rounds_match_the_public_code_rule_and_replace_the_worst():
    schedule = RoundSchedule(_config(), population=3)
    fitness = {0: [5.0, 1.0], 1: [2.0, 9.0], 2: [7.0, 3.0]}  # the worst alternates between learners 1 and 0
    for k in range(1, 11):
        reports = {i: _report(k, fitness[i][k % 2]) for i in range(3)}
        found = schedule.observe(reports, archive_size=3)
        assert found is not None and found.number == k and found.env_steps == k * STEPS_PER_EVAL
        assert found.started == (k >= 3)  # start_steps 3000 is reached at round 3, not after an interval
        expected_worst = min(range(3), key=lambda i: fitness[i][k % 2])
        assert found.exploit == (expected_worst if k >= 3 else None)
        assert found.diversify == (k >= 3)
        assert schedule.observe(reports, archive_size=3) is None  # nothing new: no second round
    assert (schedule.exploitations, schedule.phases_due) == _public_code_counts(10, start_round=3) == (8, 8)


def test_a_round_waits_for_the_slowest_learner_and_nobody_waits_for_a_round():
    schedule = RoundSchedule(_config(), population=3)
    # learner 2 is slow: the fast ones report evaluations 1..4 before it reports its first
    for k in range(1, 5):
        assert schedule.observe({0: _report(k, 1.0), 1: _report(k, 2.0), 2: _report(0, None)}, 3) is None
    found = schedule.observe({0: _report(4, 1.0), 1: _report(4, 2.0), 2: _report(1, 0.5)}, 3)
    assert found.number == 1 and found.env_steps == 1 * STEPS_PER_EVAL and not found.started
    # the slowest learner's steps decide the start: round 3 is the first past 3000 steps
    found = schedule.observe({0: _report(5, 1.0), 1: _report(5, 2.0), 2: _report(2, 0.5)}, 3)
    assert (found.number, found.started) == (2, False)
    found = schedule.observe({0: _report(6, 1.0), 1: _report(6, 2.0), 2: _report(3, 0.5)}, 3)
    assert (found.number, found.started, found.exploit) == (3, True, 2)


def test_no_start_before_the_archive_holds_m_agents():
    schedule = RoundSchedule(_config(), population=3)
    for k, size in zip(range(1, 7), [0, 1, 2, 2, 3, 5], strict=True):
        found = schedule.observe({i: _report(k, float(i)) for i in range(3)}, archive_size=size)
        assert found.started == (k >= 5), k  # steps are past the start from round 3, the archive from round 5
    assert (schedule.exploitations, schedule.phases_due) == (2, 2)


def test_unevaluated_learner_is_the_worst_and_ties_go_to_the_lowest_index():
    schedule = RoundSchedule(_config(exploitation={"start_steps": 0}), population=3)
    found = schedule.observe({0: _report(1, 4.0), 1: _report(1, 4.0), 2: _report(1, 4.0)}, 3)
    assert found.exploit == 0
    reports = {0: _report(2, 4.0), 1: LearnerReport(2, 2000, None), 2: _report(2, -9.0)}
    assert schedule.observe(reports, 3).exploit == 1


def test_a_finished_learner_holds_no_round_back_and_is_not_replaced():
    schedule = RoundSchedule(_config(exploitation={"start_steps": 0}), population=2)
    schedule.observe({0: _report(1, 1.0), 1: _report(1, 2.0)}, 2)
    found = schedule.observe({0: _report(2, -5.0, finished=True), 1: _report(2, 2.0)}, 2)
    assert found.exploit == 1  # learner 0 is worse but done training
    found = schedule.observe({0: _report(2, -5.0, finished=True), 1: _report(3, 2.0)}, 2)
    assert found is not None and found.number == 3
    assert schedule.observe({0: _report(2, -5.0, True), 1: _report(3, 2.0, True)}, 2) is None


@pytest.mark.parametrize(("every_exploit", "every_phase", "exploits", "phases"), [(1, 1, 8, 8), (2, 3, 4, 3)])
def test_every_rounds_thins_exploitation_and_phases(every_exploit, every_phase, exploits, phases):
    config = _config(exploitation={"every_rounds": every_exploit}, diversity={"every_rounds": every_phase})
    schedule = RoundSchedule(config, population=3)
    for k in range(1, 11):
        schedule.observe({i: _report(k, float(i)) for i in range(3)}, 3)
    assert (schedule.exploitations, schedule.phases_due) == (exploits, phases)
    started = [r.number for r in schedule.rounds if r.started]
    assert started[0] == 3 and next(r.number for r in schedule.rounds if r.diversify) == 3


def test_an_interval_exploits_at_the_first_round_past_each_interval():
    schedule = RoundSchedule(_config(exploitation={"interval_steps": 2500}), population=3)
    for k in range(1, 11):
        schedule.observe({i: _report(k, float(i)) for i in range(3)}, 3)
    # start at 3000 steps, then the first rounds at least 2500 steps later: 6000 and 9000
    assert [r.env_steps for r in schedule.rounds if r.exploit is not None] == [3000, 6000, 9000]
    assert schedule.phases_due == 8  # the phases keep their own rhythm


def test_pbt_and_disabled_exploitation_count_rounds_only():
    pbt = RoundSchedule(RunConfig(method="pbt", population=2, diversity={"enabled": False}), population=2)
    off = RoundSchedule(_config(exploitation={"enabled": False}), population=3)
    for k in range(1, 6):
        pbt.observe({i: _report(k, float(i)) for i in range(2)}, 2)
        off.observe({i: _report(k, float(i)) for i in range(3)}, 3)
    assert (pbt.number, pbt.exploitations, pbt.phases_due) == (5, 5, 0)
    assert (off.number, off.exploitations, off.phases_due) == (5, 0, 3)


def test_rounds_wait_for_every_learner_of_a_grown_population():
    schedule = RoundSchedule(_config(exploitation={"start_steps": 0}), population=2)
    schedule.observe({0: _report(1, 1.0), 1: _report(1, 2.0)}, 2)
    schedule.grow(3)
    assert schedule.observe({0: _report(2, 1.0), 1: _report(2, 2.0)}, 3) is None  # learner 2 not heard yet
    found = schedule.observe({0: _report(2, 1.0), 1: _report(2, 2.0), 2: _report(1, 0.0)}, 3)
    assert found.number == 2 and found.exploit == 2


def test_the_diversifier_owes_the_latest_round_and_counts_the_skipped_ones():
    ledger = PhaseLedger()
    assert ledger.owed(0, None) is None
    owed = ledger.owed(1, 3)  # round 3 is the first to call for a phase
    assert (owed.round, owed.skipped) == (3, 0)
    assert ledger.owed(1, 3) == owed  # still owed until it has run
    ledger.ran(owed)
    assert ledger.owed(1, 3) is None  # the same status republished: nothing new
    # three more rounds called for a phase while it was busy: it answers the latest, skips two
    owed = ledger.owed(4, 6)
    assert (owed.round, owed.phases_due, owed.skipped) == (6, 4, 2)
    ledger.ran(owed)
    assert ledger.owed(5, 7).skipped == 0
    # over a run: phases run + rounds skipped == phases due, whatever the timing
    ledger, ran, skipped = PhaseLedger(), 0, 0
    for due in [1, 1, 2, 5, 5, 6, 9, 9, 9, 10]:
        owed = ledger.owed(due, due + 2)
        if owed is not None:
            ledger.ran(owed)
            ran, skipped = ran + 1, skipped + owed.skipped
    assert ran + skipped == 10


def test_the_exploit_plan_says_from_which_elites_into_which_learners():
    """The round's exploitation decided in the pure module: the worst learner takes a uniform sample
    (or one of M cluster bests); EDO-CS loads the bests of M clusters into all M learners."""
    pdo = exploit_plan(_config(), 3, worst=1)
    assert (pdo.select.mode, pdo.select.k, pdo.targets) == ("sample", 1, (1,))
    clustered = exploit_plan(_config(env={"id": "Pendulum-v1", "descriptor": "action_mean"},
                                      exploitation={"start_steps": 0, "selection": "clustered"}), 3, worst=2)
    assert (clustered.select.mode, clustered.select.k, clustered.select.clusters, clustered.targets) == (
        "clustered", 1, 3, (2,))
    edo = exploit_plan(RunConfig(method="edo_cs", population=3, env={"id": "Pendulum-v1", "descriptor": "action_mean"}),
                       3, worst=0)
    assert (edo.select.mode, edo.select.k, edo.select.clusters, edo.targets) == ("clustered", 3, 3, (0, 1, 2))
    assert edo.select.parts == pdo.select.parts == "info"  # ids alone: each learner fetches its elite's state
