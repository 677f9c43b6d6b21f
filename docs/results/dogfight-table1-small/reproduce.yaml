# the experiment's spec as plan.json holds it, configs relative to this file (pdo report)
name: dogfight-table1-small
description: 'Table I at a 2-core budget (M = 3, 3 seeds, 61,440 steps per learner,
  a round every 20,480 steps): a check of the pipeline and of early dynamics, not
  of the paper''s final numbers.'
report: table1
paper: dogfight_table1
ablation: null
tasks:
- dogfight
seeds:
- 0
- 1
- 2
methods:
- name: ppo
  config: ../../../configs/dogfight/ppo.yaml
  set: []
  value: null
- name: pbt
  config: ../../../configs/dogfight/pbt.yaml
  set:
  - population=3
  value: null
- name: dvd
  config: ../../../configs/dogfight/dvd.yaml
  set:
  - population=3
  value: null
- name: dse_ucb
  config: ../../../configs/dogfight/dse-ucb.yaml
  set:
  - population=3
  value: null
- name: edo_cs
  config: ../../../configs/dogfight/edo-cs.yaml
  set:
  - population=3
  value: null
- name: pdo
  config: ../../../configs/dogfight/pdo.yaml
  set:
  - population=3
  value: null
set:
- budget.env_steps_per_learner=61440
- learner.eval_interval=5
- exploitation.start_steps=20480
mode: processes
cores_per_run: null
slurm:
  partition: null
  cpus_per_run: null
  mem_gb: 8.0
  time_min: 240
  sbatch: {}
