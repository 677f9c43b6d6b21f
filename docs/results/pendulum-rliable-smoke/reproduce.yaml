# the experiment's spec as plan.json holds it, configs relative to this file (pdo report)
name: pendulum-rliable-smoke
description: 'PPO, PBT and PDO on Pendulum-v1 (smoke configs), 5 seeds, 4,096 env
  steps per learner: a check of the report''s statistics on real runs, not of the
  paper.'
report: table1
paper: null
ablation: null
tasks:
- pendulum
seeds:
- 0
- 1
- 2
- 3
- 4
methods:
- name: ppo
  config: ../../main/configs/smoke/ppo-pendulum.yaml
  set: []
  value: null
- name: pbt
  config: ../../main/configs/smoke/pbt-pendulum.yaml
  set: []
  value: null
- name: pdo
  config: ../../main/configs/smoke/pdo-pendulum.yaml
  set: []
  value: null
set:
- budget.env_steps_per_learner=4096
mode: processes
cores_per_run: null
slurm:
  partition: null
  cpus_per_run: null
  mem_gb: 8.0
  time_min: 240
  sbatch: {}
