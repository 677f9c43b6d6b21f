# The paper's 2-agent dogfight ("2-Agent Dogfight Environment"): red learns against the scripted
# blue expert. Values from the paper and the authors' public code: PPO, MLP 128x128 tanh,
# gamma 0.999, 16 envs x 256 steps = 4096 per iteration, minibatch 256, 10 epochs, entropy 0.05,
# evaluation every 25 policy iterations (10 deterministic episodes), 3e6 steps per learner,
# exploitation after 6e5 steps, M = 5, a 10 x 10 MAP-Elites grid over (mean elevator, mean roll)
# in [-1, 1]^2, 256 states, 2-Wasserstein kernel without the std term, bandit arms {0, 0.5}.
# Diversity iterations: 20 as the paper states (the authors' public script used 10).
seed: 0
population: 5
env:
  id: pdo/Dogfight-v0
  # training: the paper's reward plus the potential-based shaping plus dense per-step terms that
  # pay as long as red points at blue (attack) and blue does not point at red (safety), and charge
  # for nearing a side of the arena (boundary), each about a lock's reward at its peak; a quarter
  # of the starts put red behind blue. Measured per step in docs/dogfight.md (issue 24).
  kwargs: {reward_mode: shaped, w_attack: 1.0, w_defend: 1.0, w_boundary: 1.0, offensive_start_share: 0.25}
  # fitness: the paper's reward (+1 lock, -1 locked, -1000 out) from the unchanged seeded starts
  eval_kwargs: {reward_mode: eval, offensive_start_share: 0.0}
  num_envs: 16
  eval_episodes: 10
  descriptor: dogfight_elevator_roll
learner:
  algo: ppo
  eval_interval: 25
  ppo:
    num_steps: 256
    learning_rate: 3.0e-4
    gamma: 0.999
    gae_lambda: 0.95
    minibatch_size: 256
    update_epochs: 10
    clip_coef: 0.2
    # the paper leaves the noise open: pbrl's initial log std (-0.5, std 0.61), no entropy bonus (at
    # 0.01 the log std rose from -0.5 to the bound of 0 in 0.5M steps; with std-1 noise even the
    # expert leaves the arena in half its episodes) and a bound of std 1 applied by projection, so
    # the log std always trains (docs/dogfight.md, issue 24; the authors' config has 0.05)
    ent_coef: 0.0
    init_log_std: -0.5
    max_log_std: 0.0
    hidden_sizes: [128, 128]
    activation: tanh
# qd_offset: the lowest possible eval episode return, -(lock_limit + 1) - 1000, so every agent
# counts positively in the QD-score (the paper's convention; derivation in docs/dogfight.md)
archive: {kind: grid, dims: [10, 10], ranges: [[-1.0, 1.0], [-1.0, 1.0]], qd_offset: -2001.0,
          fitness_bounds: [-2001.0, 1001.0]}  # the eval return's range (docs/dogfight.md)
diversity:
  kernel: w2
  include_std: false   # "without the Frobenius norm ... because we use deterministic evaluation"
  beta: 0.99
  learning_rate: 3.0e-4
  epochs: 20
  states_per_batch: 256
exploitation: {start_steps: 600000}  # the paper's "after 6e5 steps": the start; then every round (public code)
budget: {env_steps_per_learner: 3000000}
