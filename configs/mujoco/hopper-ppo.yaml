# Single PPO learner on Hopper-v5 (the learner's reference run against Stable-Baselines3).
extends: _base.yaml
run_id: hopper-ppo
method: ppo
population: 1
learner: {algo: ppo, ppo: {adam_eps: 1.0e-5}}  # Stable-Baselines3's PPO epsilon: this run is compared with it
diversity: {enabled: false}
exploitation: {enabled: false}
env: {id: Hopper-v5}
