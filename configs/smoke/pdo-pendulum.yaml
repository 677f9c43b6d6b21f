# Tiny PDO run for tests: seconds, not minutes.
run_id: smoke-pendulum
seed: 1
method: pdo
population: 2
env: {id: Pendulum-v1, num_envs: 2, eval_episodes: 2}
learner:
  algo: ppo
  eval_interval: 1
  ppo: {num_steps: 64, minibatch_size: 32, update_epochs: 2, hidden_sizes: [16, 16]}
archive: {kind: priority, capacity: 6}
diversity: {epochs: 3, states_per_batch: 64, state_buffer_size: 512}
exploitation: {interval_steps: 256}
budget: {env_steps_per_learner: 1024}
logging: {output_dir: runs/smoke, tensorboard: false, progress: false, snapshot_interval_s: 2}
