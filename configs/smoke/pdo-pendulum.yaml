# Tiny PDO run for tests: seconds, not minutes. A grid over the mean action, so that
# diversified agents can claim cells of their own.
run_id: smoke-pendulum
seed: 1
method: pdo
population: 2
env: {id: Pendulum-v1, num_envs: 2, eval_episodes: 2, descriptor: mean_action}
learner:
  algo: ppo
  eval_interval: 1
  ppo: {num_steps: 64, minibatch_size: 32, update_epochs: 2, hidden_sizes: [16, 16]}
archive: {kind: grid, dims: [40], ranges: [[-0.02, 0.02]]}  # fresh policies act near 0: fine cells
diversity: {epochs: 20, states_per_batch: 64, state_buffer_size: 512, learning_rate: 0.05, include_std: false}
exploitation: {start_steps: 256}  # then one exploitation and one diversity phase a round
budget: {env_steps_per_learner: 1024}
logging: {output_dir: runs/smoke, tensorboard: false, progress: false, snapshot_interval_s: 2}
