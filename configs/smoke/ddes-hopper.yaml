# DDES at smoke scale on Hopper-v5: two independent PPO learners, each with the DDES distance
# term over its own recent policies; no diversity phase, no exploitation, a small priority archive.
run_id: smoke-ddes-hopper
seed: 3
method: ddes
population: 2
env: {id: Hopper-v5, num_envs: 2, eval_episodes: 2}
learner:
  algo: ddes
  eval_interval: 1
  ppo: {num_steps: 64, minibatch_size: 32, update_epochs: 2, hidden_sizes: [16, 16]}
  ddes: {buffer_size: 3}  # 8 iterations: the buffer fills, then evicts
archive: {kind: priority, capacity: 4}
diversity: {enabled: false}
exploitation: {enabled: false}
budget: {env_steps_per_learner: 1024}
logging: {output_dir: runs/smoke, tensorboard: false, progress: false}
