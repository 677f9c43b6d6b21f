# Single-learner PPO baseline.
extends: _base.yaml
run_id: dogfight-ppo
method: ppo
population: 1
diversity: {enabled: false}
exploitation: {enabled: false}
