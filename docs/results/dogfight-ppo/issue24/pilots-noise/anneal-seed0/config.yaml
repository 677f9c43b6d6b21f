run_id: dogfight-ppo
seed: 0
method: ppo
population: 1
max_population: 64
env:
  id: pdo/Dogfight-v0
  kwargs:
    reward_mode: shaped
    w_attack: 1.0
    w_defend: 1.0
    w_boundary: 1.0
    offensive_start_share: 0.25
  eval_kwargs:
    reward_mode: eval
    offensive_start_share: 0.0
  num_envs: 16
  eval_episodes: 10
  descriptor: dogfight_elevator_roll
  packages: []
learner:
  algo: ppo
  ppo:
    num_steps: 256
    learning_rate: 0.0003
    anneal_lr: true
    gamma: 0.999
    gae_lambda: 0.95
    minibatch_size: 256
    update_epochs: 10
    clip_coef: 0.2
    clip_vloss: true
    ent_coef: 0.0
    vf_coef: 0.5
    max_grad_norm: 0.5
    clip_grad_per_network: false
    weight_decay: 0.0
    adam_eps: 1.0e-05
    norm_adv: true
    target_kl: null
    normalize_obs: true
    normalize_reward: true
    obs_clip: 10.0
    reward_clip: 10.0
    hidden_sizes:
    - 128
    - 128
    activation: tanh
    init_log_std: -0.5
    max_log_std: -0.45
    max_log_std_final: -1.6
    max_log_std_anneal_steps: 800000
    state_std_range: null
    compile: false
  ppg:
    n_pi: 10
    epoch_pi: 4
    epoch_vf: 4
    epoch_aux: 6
    beta_clone: 1.0
    aux_minibatch_size: 256
    aux_learning_rate: 0.0003
  ddes:
    base: ppo
    buffer_size: 5
    refresh_interval: 1
    distance: kl
    alpha_mode: distance
    initial_alpha: 0.1
    delta: 0.05
    grow: 1.01
    shrink: 0.99
    max_alpha: null
  eval_interval: 25
  torch_threads: 1
archive:
  fitness_bounds:
  - -2001.0
  - 1001.0
  descriptor_bound: 1000000.0
  queries:
    per_asker: 8
    poll_queries: 16
    poll_budget_s: 0.05
    max_age_s: 30.0
    select_states: 1024
    select_window_s: 10.0
    states_per_select: 32
  kind: grid
  dims:
  - 10
  - 10
  ranges:
  - - -1.0
    - 1.0
  - - -1.0
    - 1.0
  qd_offset: -2001.0
diversity:
  enabled: false
  kernel: w2
  include_std: false
  normalization: pooled
  beta: 0.99
  objective: logdet
  learning_rate: 0.0003
  epochs: 20
  states_per_batch: 256
  selection: null
  state_buffer_size: 8192
  every_rounds: 1
exploitation:
  enabled: false
  start_steps: 600000
  every_rounds: 1
  interval_steps: null
  selection: uniform
bandit:
  algorithm: thompson
  arms:
  - 0.0
  - 0.5
  ucb_c: 1.0
lockstep:
  sample_size: 256
  gather_timeout_s: 30.0
  stale_s: 60.0
budget:
  env_steps_per_learner: 3000000
  wall_time_s: null
logging:
  output_dir: runs
  tensorboard: true
  progress: false
  snapshot_interval_s: 60.0
  min_free_disk_mb: 1024.0
zenoh:
  listen:
  - tcp/127.0.0.1:7447
  connect: []
  multicast_scouting: false
  lease_ms: 2500
  coordinator_timeout_s: 5.0
  join_hold_s: 20.0
  joins_per_host: 2
  joins_pending_max: 8
  stall_after_s: 300.0
  message_caps:
    small_mib: 1.0
    state_sample_mib: 64.0
    lockstep_mib: 256.0
  config_file: null
  access_control: true
