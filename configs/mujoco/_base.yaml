# MuJoCo experiments of the paper ("Performance on MuJoCo Environments"), on the v5 tasks
# (the paper used v3, which no longer runs with current mujoco). Values from the paper and the
# authors' public code: PPG base learner, MLP 64x64 tanh, 16 envs x 128 steps = 2048 per
# iteration, evaluation every 10 policy iterations (10 deterministic episodes), M = 5, a
# fitness priority queue of capacity 10, 5 diversity epochs, beta 0.99, 256 states, Adam 3e-4.
seed: 0
population: 5
env: {num_envs: 16, eval_episodes: 10}
learner:
  algo: ppg
  eval_interval: 10
  ppo:
    num_steps: 128
    learning_rate: 3.0e-4
    gamma: 0.99
    gae_lambda: 0.95
    minibatch_size: 64
    clip_coef: 0.2
    ent_coef: 0.0
    max_grad_norm: 0.5
    hidden_sizes: [64, 64]
    activation: tanh
    normalize_obs: true
    normalize_reward: true
    adam_eps: 1.0e-8  # pbrl's optimisers leave torch's default (docs/implementation_details.md, "Adam epsilon")
  ppg: {n_pi: 10, epoch_pi: 4, epoch_vf: 4, epoch_aux: 6, beta_clone: 1.0, aux_minibatch_size: 256,
        aux_learning_rate: 3.0e-4}
archive: {kind: priority, capacity: 10}
diversity:
  kernel: w2
  include_std: false   # the authors' code leaves the std term out (DSE alpha=None)
  beta: 0.99
  learning_rate: 3.0e-4
  epochs: 5
  states_per_batch: 256
# public code: start_exploit_timestep 2e5 (train_pdo_mujoco.py), then every round; the paper's text implies
# the dogfight's 6e5 (docs/implementation_details.md, "Configs")
exploitation: {start_steps: 200000}
budget: {env_steps_per_learner: 1000000}
