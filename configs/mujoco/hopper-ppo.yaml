# Single PPO learner on Hopper-v5 (the learner's reference run against Stable-Baselines3).
extends: _base.yaml
run_id: hopper-ppo
method: ppo
population: 1
learner: {algo: ppo}
diversity: {enabled: false}
exploitation: {enabled: false}
env: {id: Hopper-v5}
