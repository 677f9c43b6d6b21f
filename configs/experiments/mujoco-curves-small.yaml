# The MuJoCo curves' twin for a 2-core machine, under 90 minutes: Hopper only, 3 seeds, M = 5,
# 81,920 env steps per learner (about 70 minutes at the rates of docs/experiments.md; the paper
# runs 1e6), exploitation from 20,480 steps (the paper's 2e5 scaled by a tenth).
name: mujoco-curves-small
description: >-
  The MuJoCo curves on Hopper at a 2-core budget (M = 5, 3 seeds, 81,920 steps per learner).
report: curves
tasks: [hopper]
seeds: [0, 1, 2]
set:
  - budget.env_steps_per_learner=81920
  - exploitation.start_steps=20480
methods:
  - {name: ppg, config: "../mujoco/{task}-ppg.yaml"}
  - {name: pbt, config: "../mujoco/{task}-pbt.yaml"}
  - {name: dvd, config: "../mujoco/{task}-dvd.yaml"}
  - {name: dse_ucb, config: "../mujoco/{task}-dse-ucb.yaml"}
  - {name: ddes, config: "../mujoco/{task}-ddes.yaml"}
  - {name: pdo, config: "../mujoco/{task}-pdo.yaml"}
