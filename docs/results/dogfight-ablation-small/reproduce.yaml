# the experiment's spec as plan.json holds it, configs relative to this file (pdo report)
name: dogfight-ablation-small
description: The diversity-epochs ablation at a 2-core budget (0, 5, 20 epochs; M
  = 3; 3 seeds; 102,400 steps per learner).
report: ablation
paper: null
ablation: diversity epochs
tasks:
- dogfight
seeds:
- 0
- 1
- 2
methods:
- name: epochs-0
  config: ../../../configs/dogfight/pbt.yaml
  set: []
  value: 0.0
- name: epochs-5
  config: ../../../configs/dogfight/pdo.yaml
  set:
  - diversity.epochs=5
  value: 5.0
- name: epochs-20
  config: ../../../configs/dogfight/pdo.yaml
  set:
  - diversity.epochs=20
  value: 20.0
- name: epochs-20-pooled-logdet
  config: ../../../configs/dogfight/pdo.yaml
  set:
  - diversity.epochs=20
  - diversity.normalization=pooled
  - diversity.objective=logdet
  value: 20.0
set:
- population=3
- budget.env_steps_per_learner=102400
- learner.eval_interval=5
- exploitation.start_steps=40960
mode: processes
cores_per_run: null
slurm:
  partition: null
  cpus_per_run: null
  mem_gb: 8.0
  time_min: 240
  sbatch: {}
