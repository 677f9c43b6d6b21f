# The ablation's twin for a 2-core machine: 0, 5 and 20 diversity epochs (the authors' per-state det), and 20
# epochs of the pooled log det (issue 25: the ablation reports both objectives), 3 seeds,
# M = 3 (the paper: 5), 102,400 steps per learner (measured: 86 minutes for the 12 runs, 2026-12-22), with
# the scaled rhythm of dogfight-table1-small.yaml (a round every 20,480 steps).
name: dogfight-ablation-small
description: >-
  The diversity-epochs ablation at a 2-core budget (0, 5, 20 epochs; M = 3; 3 seeds; 102,400 steps
  per learner).
report: ablation
ablation: diversity epochs
tasks: [dogfight]
seeds: [0, 1, 2]
set:
  - population=3
  - budget.env_steps_per_learner=102400
  - learner.eval_interval=5
  - exploitation.start_steps=40960
methods:
  - {name: epochs-0, config: ../dogfight/pbt.yaml, value: 0}
  - {name: epochs-5, config: ../dogfight/pdo.yaml, set: [diversity.epochs=5], value: 5}
  - {name: epochs-20, config: ../dogfight/pdo.yaml, set: [diversity.epochs=20], value: 20}
  - {name: epochs-20-pooled-logdet, config: ../dogfight/pdo.yaml, set: [diversity.epochs=20, diversity.normalization=pooled, diversity.objective=logdet], value: 20}
