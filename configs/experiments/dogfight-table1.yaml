# The paper's Table I: the dogfight, M = 5 learners, 3e6 env steps per learner, 5 seeds, for
# the table's five methods, plus single-learner PPO as the reference the paper also trains.
# Compute (docs/experiments.md): about 390M env steps.
name: dogfight-table1
description: >-
  The paper's Table I (2-agent dogfight, M = 5, 3e6 steps per learner): max fitness, QD-score and
  coverage of PBT, DvD, DSE-UCB, EDO-CS and PDO, with PPO alone as the reference.
report: table1
paper: dogfight_table1
tasks: [dogfight]
seeds: [0, 1, 2, 3, 4]
methods:
  - {name: ppo, config: ../dogfight/ppo.yaml}
  - {name: pbt, config: ../dogfight/pbt.yaml}
  - {name: dvd, config: ../dogfight/dvd.yaml}
  - {name: dse_ucb, config: ../dogfight/dse-ucb.yaml}
  - {name: edo_cs, config: ../dogfight/edo-cs.yaml}
  - {name: pdo, config: ../dogfight/pdo.yaml}
