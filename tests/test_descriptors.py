"""Behaviour descriptors, and the learner's evaluation that reports them."""

import numpy as np
import pytest

from pdo.config import RunConfig
from pdo.envs.descriptors import EpisodeRecord, descriptor_names, get_descriptor
from pdo.learner.ppo import PPOLearner


def test_dogfight_descriptor_from_actions_or_info():
    actions = np.array([[0.0, 0.5, -1.0, 0.0], [0.0, -0.1, 3.0, 0.0]])
    describe = get_descriptor("dogfight_elevator_roll")
    np.testing.assert_allclose(describe(EpisodeRecord(actions)), [0.2, 0.0])
    np.testing.assert_allclose(describe(EpisodeRecord(actions, {"descriptor": [0.3, 0.4]})), [0.3, 0.4])


def test_unknown_descriptor_names_the_known_ones():
    with pytest.raises(ValueError, match="humanoid_com_x_length"):
        get_descriptor("nope")
    assert "mean_action" in descriptor_names()


def test_humanoid_evaluation_reports_fitness_and_descriptor():
    config = RunConfig(
        method="ppo", population=1,
        env={"id": "Humanoid-v5", "num_envs": 1, "eval_episodes": 2, "descriptor": "humanoid_com_x_length"},
        learner={"algo": "ppo", "ppo": {"num_steps": 64, "minibatch_size": 64}},
    )
    learner = PPOLearner(config, seed=0)
    evaluation = learner.evaluate()
    learner.close()
    assert len(evaluation.returns) == 2 and evaluation.fitness == pytest.approx(np.mean(evaluation.returns))
    assert evaluation.descriptor.shape == (2,)
    assert ((evaluation.descriptor >= 0) & (evaluation.descriptor <= 1)).all()
    # a falling humanoid: the length term is the mean episode length / 1000
    assert evaluation.descriptor[1] == pytest.approx(np.mean(evaluation.lengths) / 1000)
