"""Reward learner role: PPO / PPG on Gymnasium tasks, evaluation, full learner state."""
