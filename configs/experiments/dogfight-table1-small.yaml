# Table I's twin for a 2-core machine, under 90 minutes: the same methods and M = 5, 3 seeds,
# 61,440 env steps per learner (about 75 minutes at the rates measured in docs/experiments.md).
# At this budget dogfight agents still mostly leave the arena, so the archives compare crashes,
# not tactics: a PPO learner stops leaving the arena from about 1.2M steps (docs/dogfight.md),
# which for this matrix is about a day on 2 cores (docs/experiments.md). The paper's rhythm is scaled with the
# budget: an evaluation round every 5 policy iterations (20,480 steps) instead of 25,
# exploitation from 20,480 steps (the second round).
name: dogfight-table1-small
description: >-
  Table I at a 2-core budget (M = 5, 3 seeds, 61,440 steps per learner, a round every 20,480
  steps): a check of the pipeline and of early dynamics, not of the paper's final numbers.
report: table1
paper: dogfight_table1
tasks: [dogfight]
seeds: [0, 1, 2]
set:
  - budget.env_steps_per_learner=61440
  - learner.eval_interval=5
  - exploitation.start_steps=20480
methods:
  - {name: ppo, config: ../dogfight/ppo.yaml}
  - {name: pbt, config: ../dogfight/pbt.yaml}
  - {name: dvd, config: ../dogfight/dvd.yaml}
  - {name: dse_ucb, config: ../dogfight/dse-ucb.yaml}
  - {name: edo_cs, config: ../dogfight/edo-cs.yaml}
  - {name: pdo, config: ../dogfight/pdo.yaml}
