# The paper's MuJoCo figure: the best agent's return against env steps for PPG, PBT, DvD, DSE-UCB,
# DDES and PDO on Hopper, Walker2d, Ant and Humanoid (v5 here; the paper used v3), M = 5 PPG
# learners, 1e6 steps per learner, 5 seeds.
name: mujoco-curves
description: >-
  The paper's MuJoCo curves (M = 5 PPG learners, 1e6 steps each, 5 seeds): the best agent's
  return against env steps, per method and task.
report: curves
tasks: [hopper, walker2d, ant, humanoid]
seeds: [0, 1, 2, 3, 4]
methods:
  - {name: ppg, config: "../mujoco/{task}-ppg.yaml"}
  - {name: pbt, config: "../mujoco/{task}-pbt.yaml"}
  - {name: dvd, config: "../mujoco/{task}-dvd.yaml"}
  - {name: dse_ucb, config: "../mujoco/{task}-dse-ucb.yaml"}
  - {name: ddes, config: "../mujoco/{task}-ddes.yaml"}
  - {name: pdo, config: "../mujoco/{task}-pdo.yaml"}
