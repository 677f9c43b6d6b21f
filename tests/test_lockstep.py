"""The DvD lockstep hub (pure): who is in a step, which states it draws, whose gradient goes where."""

import numpy as np
import pytest
import torch

from pdo.algorithms.joint_diversity import joint_output_gradients
from pdo.algorithms.lockstep import HubSettings, LockstepHub
from pdo.wire.protocol import LockstepObs, LockstepOutputs, WireTensor, tensor_dict

OBS_DIM, ACTIONS, SAMPLE = 3, 2, 5


def _hub(population=2, **settings) -> LockstepHub:
    options = dict(obs_dim=OBS_DIM, action_dim=ACTIONS, population=population, sample_size=SAMPLE,
                   gather_timeout_s=1.0, stale_s=5.0, include_std=False, normalization="per_state")
    return LockstepHub(HubSettings(**(options | settings)), np.random.default_rng(7), weight=0.5)


def _obs(learner: int, seq: int, rows: int = 4) -> LockstepObs:
    values = np.arange(rows * OBS_DIM, dtype=np.float32).reshape(rows, OBS_DIM) + 100 * learner
    return LockstepObs(learner=learner, seq=seq, obs=WireTensor.from_array(values))


def _outputs(learner: int, step: int, shift: float) -> LockstepOutputs:
    means = torch.linspace(-1, 1, SAMPLE * ACTIONS).reshape(SAMPLE, ACTIONS) * (1 + shift) + shift
    return LockstepOutputs(learner=learner, step=step, outputs=tensor_dict({"means": means,
                                                                            "stds": torch.full_like(means, 0.5)}))


def test_a_step_opens_when_everyone_sent_and_draws_from_the_union_with_its_rng():
    hub = _hub()
    hub.offer_obs(_obs(0, seq=3), now=0.0)
    assert hub.poll(0.1) == (None, [])  # learner 1 is expected (the population) and has not sent
    hub.offer_obs(_obs(1, seq=9), now=0.2)
    states, replies = hub.poll(0.2)
    assert replies == [] and states.step == 0 and states.weight == 0.5
    assert states.members == [(0, 3), (1, 9)]
    pool = np.concatenate([_obs(0, 3).obs.to_numpy(), _obs(1, 9).obs.to_numpy()])
    expected = pool[np.random.default_rng(7).integers(8, size=SAMPLE)]  # with replacement, the hub's rng
    assert np.array_equal(states.states.to_numpy(), expected)


def test_each_member_gets_its_own_slice_of_the_joint_gradient():
    hub = _hub()
    for learner, seq in ((0, 0), (1, 0)):
        hub.offer_obs(_obs(learner, seq), 0.0)
    states, _ = hub.poll(0.0)
    first, second = _outputs(0, states.step, 0.0), _outputs(1, states.step, 0.3)
    assert hub.offer_outputs(first, 0.1) == [] and hub.poll(0.1) == (None, [])  # waits for learner 1
    hub.offer_outputs(second, 0.2)
    _, replies = hub.poll(0.2)
    direct = joint_output_gradients("w2", [{k: torch.as_tensor(v.to_numpy()).double() for k, v in m.outputs.items()}
                                           for m in (first, second)], 0.99, 0.5, include_std=False,
                                    normalization="per_state")
    assert [index for index, _ in replies] == [0, 1]
    for (_, reply), grads in zip(replies, direct.grads, strict=True):
        assert reply.members == [0, 1] and reply.det == pytest.approx(direct.det)
        assert set(reply.grads) == {"means"}  # no std term: the stds get no gradient and are not sent
        np.testing.assert_allclose(reply.grads["means"].to_numpy(), grads["means"].numpy(), rtol=1e-6, atol=1e-9)
    assert np.abs(replies[0][1].grads["means"].to_numpy()).sum() > 0
    record = hub.records[-1]
    assert (record.members, record.answered, record.weight, hub.step) == ([0, 1], [0, 1], 0.5, 1)


def test_an_absent_learner_is_waited_for_one_timeout_then_left_out():
    hub = _hub()
    hub.offer_obs(_obs(0, 0), 0.0)
    assert hub.poll(0.99)[0] is None
    states, _ = hub.poll(1.0)  # the gather timeout: learner 0 alone
    assert states.members == [(0, 0)]
    hub.offer_outputs(_outputs(0, states.step, 0.0), 1.1)
    _, replies = hub.poll(1.1)
    assert [(i, r.grads, r.det, r.members) for i, r in replies] == [(0, {}, None, [0])]  # no determinant of one


def test_a_member_that_does_not_answer_is_left_out_of_the_determinant():
    hub = _hub(population=3)
    for learner in range(3):
        hub.offer_obs(_obs(learner, 0), 0.0)
    states, _ = hub.poll(0.0)
    hub.offer_outputs(_outputs(0, states.step, 0.0), 0.1)
    hub.offer_outputs(_outputs(2, states.step, 0.4), 0.1)
    assert hub.poll(0.5) == (None, [])
    _, replies = hub.poll(1.1)
    by_learner = dict(replies)
    assert sorted(by_learner) == [0, 1, 2]
    assert by_learner[1].grads == {} and by_learner[0].members == [0, 2] and by_learner[0].grads


def test_late_and_unfit_messages_change_nothing():
    hub = _hub()
    assert not hub.offer_obs(LockstepObs(learner=0, seq=0, obs=WireTensor.from_array(np.zeros((2, 5), np.float32))),
                             0.0)
    assert hub.poll(5.0) == (None, []) and hub.rejected == 1  # no step opened from a wrong width
    late = hub.offer_outputs(_outputs(1, step=4, shift=0.0), 0.0)
    assert [(i, r.step, r.grads) for i, r in late] == [(1, 4, {})]  # answered at once, empty
    for learner in (0, 1):
        hub.offer_obs(_obs(learner, 1), 1.0)
    states, _ = hub.poll(1.0)
    wrong = LockstepOutputs(learner=1, step=states.step, outputs=tensor_dict({"means": torch.zeros(SAMPLE, 7),
                                                                              "stds": torch.ones(SAMPLE, 7)}))
    hub.offer_outputs(_outputs(0, states.step, 0.0), 1.1)
    hub.offer_outputs(wrong, 1.1)
    _, replies = hub.poll(2.2)
    assert dict(replies)[1].grads == {} and dict(replies)[0].members == [0]


def test_a_stale_learner_is_not_waited_for_and_a_new_one_is():
    hub = _hub(population=2)
    hub.offer_obs(_obs(0, 0), 6.0)  # learner 1 never came: past stale_s since the start, not expected
    states, _ = hub.poll(6.0)
    assert states.members == [(0, 0)]
    hub.offer_outputs(_outputs(0, states.step, 0.0), 6.0)
    hub.poll(6.0)
    hub.offer_obs(_obs(3, 0), 6.5)  # a joiner outside the population is expected once heard from
    hub.offer_obs(_obs(0, 1), 6.6)
    states, _ = hub.poll(6.6)
    assert states.members == [(0, 1), (3, 0)]
