# Table I's twin for a 2-core machine, under 90 minutes: the same methods and M = 5, 3 seeds,
# 204,800 env steps per learner. Sized from measured rates (docs/experiments.md): at this budget
# dogfight agents still mostly leave the arena, so the archives compare crashes, not tactics; a
# PPO learner stops leaving the arena from about 1.6M steps (docs/dogfight.md), which on 2 cores
# takes hours, not 90 minutes. The paper's rhythm is scaled with the budget: an evaluation round
# every 10 policy iterations (40,960 steps) instead of 25, exploitation from round 2.
name: dogfight-table1-small
description: >-
  Table I at a 2-core budget (M = 5, 3 seeds, 204,800 steps per learner, a round every 40,960
  steps): a check of the pipeline and of early dynamics, not of the paper's final numbers.
report: table1
paper: dogfight_table1
tasks: [dogfight]
seeds: [0, 1, 2]
set:
  - budget.env_steps_per_learner=204800
  - learner.eval_interval=10
  - exploitation.start_steps=81920
methods:
  - {name: ppo, config: ../dogfight/ppo.yaml}
  - {name: pbt, config: ../dogfight/pbt.yaml}
  - {name: dvd, config: ../dogfight/dvd.yaml}
  - {name: dse_ucb, config: ../dogfight/dse-ucb.yaml}
  - {name: edo_cs, config: ../dogfight/edo-cs.yaml}
  - {name: pdo, config: ../dogfight/pdo.yaml}
