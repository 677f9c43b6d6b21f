run_id: hopper-dvd
seed: 1
method: dvd
population: 2
max_population: 64
env:
  id: Hopper-v5
  kwargs: {}
  eval_kwargs: {}
  num_envs: 16
  eval_episodes: 10
  descriptor: null
  packages: []
learner:
  algo: ppg
  ppo:
    num_steps: 128
    learning_rate: 0.0003
    anneal_lr: true
    gamma: 0.99
    gae_lambda: 0.95
    minibatch_size: 64
    update_epochs: 10
    clip_coef: 0.2
    clip_vloss: true
    ent_coef: 0.0
    vf_coef: 0.5
    max_grad_norm: 0.5
    clip_grad_per_network: false
    weight_decay: 0.0
    adam_eps: 1.0e-08
    norm_adv: true
    target_kl: null
    normalize_obs: true
    normalize_reward: true
    obs_clip: 10.0
    reward_clip: 10.0
    hidden_sizes:
    - 64
    - 64
    activation: tanh
    init_log_std: 0.0
    max_log_std: null
    max_log_std_final: null
    max_log_std_anneal_steps: null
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
  eval_interval: 2
  torch_threads: 1
archive:
  fitness_bounds:
  - -1000000000.0
  - 1000000000.0
  descriptor_bound: 1000000.0
  queries:
    per_asker: 8
    poll_queries: 16
    poll_budget_s: 0.05
    max_age_s: 30.0
    select_states: 1024
    select_window_s: 10.0
    states_per_select: 32
  kind: priority
  capacity: 10
  qd_offset: 0.0
diversity:
  enabled: false
  kernel: w2
  include_std: false
  normalization: per_state
  beta: 0.99
  objective: logdet
  learning_rate: 0.0003
  epochs: 5
  states_per_batch: 256
  selection: null
  state_buffer_size: 8192
  every_rounds: 1
exploitation:
  enabled: true
  start_steps: 200000
  every_rounds: 1
  interval_steps: null
  selection: uniform
bandit:
  algorithm: thompson
  arms:
  - 0.5
  ucb_c: 1.0
lockstep:
  sample_size: 256
  gather_timeout_s: 30.0
  stale_s: 60.0
budget:
  env_steps_per_learner: 20480
  wall_time_s: null
logging:
  output_dir: runs
  tensorboard: true
  progress: false
  snapshot_interval_s: 60.0
  min_free_disk_mb: 1024.0
zenoh:
  listen:
  - tcp/127.0.0.1:17832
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
