# The paper's ablation: PDO on the dogfight with different numbers of diversity epochs per
# auxiliary phase; 0 is PDO without its auxiliary phase, i.e. PBT. M = 5, 3e6 steps, 5 seeds.
name: dogfight-ablation
description: >-
  The ablation over the number of diversity epochs in PDO's auxiliary phase (0: PBT), on the
  dogfight: max fitness, min fitness, coverage and QD-score.
report: ablation
ablation: diversity epochs
tasks: [dogfight]
seeds: [0, 1, 2, 3, 4]
methods:
  - {name: epochs-0, config: ../dogfight/pbt.yaml, value: 0}
  - {name: epochs-5, config: ../dogfight/pdo.yaml, set: [diversity.epochs=5], value: 5}
  - {name: epochs-10, config: ../dogfight/pdo.yaml, set: [diversity.epochs=10], value: 10}
  - {name: epochs-20, config: ../dogfight/pdo.yaml, set: [diversity.epochs=20], value: 20}
  - {name: epochs-40, config: ../dogfight/pdo.yaml, set: [diversity.epochs=40], value: 40}
  - {name: epochs-20-pooled-logdet, config: ../dogfight/pdo.yaml, set: [diversity.epochs=20, diversity.normalization=pooled, diversity.objective=logdet], value: 20}
