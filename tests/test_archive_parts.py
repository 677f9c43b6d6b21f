"""Partial reads and writes of agents: ids only for the coordinator, the policy part for the
diversifier, diversified agents completed from their parents so the archive holds whole agents."""

import numpy as np
import pytest

from pdo.archive_service.book import ArchiveBook
from pdo.config import GridArchiveConfig, PriorityArchiveConfig
from pdo.wire import protocol
from pdo.wire.protocol import AgentSubmission, EliteInfo, ErrorReply, SelectRequest


def _state(seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "policy.net.0.weight": rng.standard_normal((4, 3)).astype(np.float32),
        "policy.log_std": rng.standard_normal(2).astype(np.float32),
        "obs_norm.mean": rng.standard_normal(3),
        "value.net.0.weight": rng.standard_normal((4, 3)).astype(np.float32),
        "optim.0.exp_avg": rng.standard_normal((4, 3)).astype(np.float32),
        "counters.env_steps": np.array(seed * 100, np.int64),
    }


def _submit(book, name, fitness, state, parent=None, descriptor=None):
    info = EliteInfo(id=name, fitness=fitness, descriptor=descriptor, origin="diversity" if parent else "reward")
    return book.submit(AgentSubmission(request_id=name, info=info, state=protocol.tensor_dict(state), parent=parent))


def _policy_part(state):
    return {k: v for k, v in state.items() if k.startswith(("policy.", "obs_norm."))}


def test_info_and_policy_parts_carry_only_what_they_say(tmp_path):
    book = ArchiveBook(PriorityArchiveConfig(capacity=4), tmp_path)
    _submit(book, "a", 1.0, _state(1))
    info = book.select(SelectRequest(mode="sample", k=1, parts="info")).elites[0]
    assert info.info.id == "a" and info.state == {}
    policy = book.select(SelectRequest(mode="top", k=1, parts="policy")).elites[0]
    assert set(policy.state) == {"policy.net.0.weight", "policy.log_std", "obs_norm.mean"}
    full = book.select(SelectRequest(mode="top", k=1)).elites[0]
    assert set(full.state) == set(_state(1))
    book.close()


def test_a_diversified_policy_is_completed_from_its_parent(tmp_path):
    book = ArchiveBook(PriorityArchiveConfig(capacity=4), tmp_path)
    parent = _state(1)
    _submit(book, "p", 1.0, parent)
    book.select(SelectRequest(mode="top", k=1, parts="policy"))
    changed = _policy_part(parent) | {"policy.log_std": np.full(2, 0.5, np.float32)}
    assert _submit(book, "d", 2.0, changed, parent="p").inserted
    stored = book.archive.get("d").agent["state"]
    assert set(stored) == set(parent)
    np.testing.assert_array_equal(stored["policy.log_std"], np.full(2, 0.5, np.float32))
    for name in ("value.net.0.weight", "optim.0.exp_avg", "counters.env_steps", "obs_norm.mean"):
        np.testing.assert_array_equal(stored[name], parent[name])
    book.journal.close()  # the journal holds the completed agent: a restart restores it whole
    again = ArchiveBook(PriorityArchiveConfig(capacity=4), tmp_path)
    np.testing.assert_array_equal(again.archive.get("d").agent["state"]["optim.0.exp_avg"], parent["optim.0.exp_avg"])


def test_a_parent_evicted_during_the_phase_still_completes_its_child(tmp_path):
    book = ArchiveBook(PriorityArchiveConfig(capacity=1), tmp_path)
    parent = _state(1)
    _submit(book, "p", 1.0, parent)
    book.select(SelectRequest(mode="top", k=1, parts="policy"))  # handed out to the diversifier
    _submit(book, "better", 5.0, _state(2))  # evicts p meanwhile
    assert "p" not in book.archive
    assert _submit(book, "d", 6.0, _policy_part(parent), parent="p").inserted
    np.testing.assert_array_equal(book.archive.get("d").agent["state"]["value.net.0.weight"],
                                  parent["value.net.0.weight"])
    book.close()


@pytest.mark.parametrize("problem", ["unknown parent", "missing tensor", "extra tensor", "wrong shape"])
def test_bad_partial_submissions_are_refused_and_change_nothing(tmp_path, problem):
    book = ArchiveBook(PriorityArchiveConfig(capacity=4), tmp_path)
    parent = _state(1)
    _submit(book, "p", 1.0, parent)
    part, parent_id = _policy_part(parent), "p"
    if problem == "unknown parent":
        parent_id = "nobody"
    elif problem == "missing tensor":
        del part["obs_norm.mean"]
    elif problem == "extra tensor":
        part["value.net.0.weight"] = parent["value.net.0.weight"]
    else:
        part["policy.log_std"] = np.zeros(3, np.float32)
    before = [(e.id, e.fitness) for e in book.archive]
    reply = _submit(book, "d", 9.0, part, parent=parent_id)
    assert isinstance(reply, ErrorReply) and "d" in reply.error
    assert [(e.id, e.fitness) for e in book.archive] == before and book.stats().num_submissions == 1
    book.close()


def test_clustered_selection_draws_k_of_the_cluster_bests(tmp_path):
    book = ArchiveBook(GridArchiveConfig(dims=[10, 10], ranges=[(0.0, 1.0), (0.0, 1.0)]), tmp_path, seed=3)
    # three tight groups of elites; the fittest of each group is the one clustering must find
    groups = {(0.1, 0.1): [1.0, 4.0], (0.9, 0.1): [2.0, 7.0], (0.5, 0.9): [3.0, 5.0]}
    best = set()
    for g, ((x, y), fitnesses) in enumerate(groups.items()):
        for j, fitness in enumerate(fitnesses):
            name = f"g{g}-{j}"
            _submit(book, name, fitness, _state(g * 10 + j), descriptor=[x + 0.1 * j * (x < 0.5), y + 0.1 * j])
            best.add(name) if fitness == max(fitnesses) else None
    all_three = book.select(SelectRequest(mode="clustered", k=3, parts="info")).elites
    assert {e.info.id for e in all_three} == best
    drawn = set()
    for seed in range(10):  # one of the M cluster bests, not always the global best (k = 1 cluster)
        one = book.select(SelectRequest(mode="clustered", k=1, clusters=3, parts="info", seed=seed)).elites
        assert len(one) == 1 and one[0].info.id in best
        drawn.add(one[0].info.id)
    assert len(drawn) >= 2
    with pytest.raises(ValueError, match="clusters"):
        SelectRequest(mode="sample", k=1, clusters=3)
    book.close()
