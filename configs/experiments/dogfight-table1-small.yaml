# Table I's twin for a 2-core machine, under 90 minutes: the same methods, 3 seeds, M = 3 (the
# paper: 5) and 61,440 env steps per learner: about 67 minutes, from the wall times of its first
# runs at M = 5 (docs/experiments.md: at M = 5 it took about 100). M = 3 also lets the archive
# reach M elites, which the exploitation and the diversity phase wait for.
# At this budget dogfight agents still mostly leave the arena, so the archives compare crashes,
# not tactics: a PPO learner stops leaving the arena from about 1.2M steps (docs/dogfight.md),
# which for this matrix is about a day on 2 cores (docs/experiments.md). The paper's rhythm is scaled with the
# budget: an evaluation round every 5 policy iterations (20,480 steps) instead of 25,
# exploitation from 20,480 steps (the second round).
name: dogfight-table1-small
description: >-
  Table I at a 2-core budget (M = 3, 3 seeds, 61,440 steps per learner, a round every 20,480
  steps): a check of the pipeline and of early dynamics, not of the paper's final numbers.
report: table1
paper: dogfight_table1
tasks: [dogfight]
seeds: [0, 1, 2]
set:
  - budget.env_steps_per_learner=61440
  - learner.eval_interval=5
  - exploitation.start_steps=20480
methods:  # the population methods at M = 3; PPO/PPG train one learner
  - {name: ppo, config: ../dogfight/ppo.yaml}
  - {name: pbt, config: ../dogfight/pbt.yaml, set: [population=3]}
  - {name: dvd, config: ../dogfight/dvd.yaml, set: [population=3]}
  - {name: dse_ucb, config: ../dogfight/dse-ucb.yaml, set: [population=3]}
  - {name: edo_cs, config: ../dogfight/edo-cs.yaml, set: [population=3]}
  - {name: pdo, config: ../dogfight/pdo.yaml, set: [population=3]}
