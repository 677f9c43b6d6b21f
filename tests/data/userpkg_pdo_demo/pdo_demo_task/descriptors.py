"""The task's behaviour descriptor: where the point ended, in [-1, 1] (``env.descriptor:
pdo_demo_task.descriptors:final_position``, or the registered name ``demo_final_position``)."""

import numpy as np

from pdo.envs.descriptors import EpisodeRecord


def final_position(episode: EpisodeRecord) -> np.ndarray:
    return np.clip(np.array([episode.final_info["position"]], np.float64), -1.0, 1.0)


NOT_A_FUNCTION = 3  # for the test of a reference to something that cannot be called
