# The MuJoCo curves' twin for a 2-core machine, under 90 minutes: Hopper only, 3 seeds, M = 5,
# 102,400 env steps per learner (a tenth of the paper's), exploitation from 20,480 steps (the
# paper's 2e5 scaled the same way). Sized from measured rates in docs/experiments.md.
name: mujoco-curves-small
description: >-
  The MuJoCo curves on Hopper at a 2-core budget (M = 5, 3 seeds, 102,400 steps per learner).
report: curves
tasks: [hopper]
seeds: [0, 1, 2]
set:
  - budget.env_steps_per_learner=102400
  - exploitation.start_steps=20480
methods:
  - {name: ppg, config: "../mujoco/{task}-ppg.yaml"}
  - {name: pbt, config: "../mujoco/{task}-pbt.yaml"}
  - {name: dvd, config: "../mujoco/{task}-dvd.yaml"}
  - {name: dse_ucb, config: "../mujoco/{task}-dse-ucb.yaml"}
  - {name: ddes, config: "../mujoco/{task}-ddes.yaml"}
  - {name: pdo, config: "../mujoco/{task}-pdo.yaml"}
