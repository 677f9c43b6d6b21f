# The MuJoCo curves' twin for a 2-core machine, under 90 minutes: Hopper only, 3 seeds, M = 3 (the
# paper: 5), 81,920 env steps per learner (the paper: 1e6): about 60 minutes, scaled from the
# measured wall times of docs/experiments.md. Exploitation from 20,480 steps (the public code's 2e5 scaled
# by a tenth).
name: mujoco-curves-small
description: >-
  The MuJoCo curves on Hopper at a 2-core budget (M = 3, 3 seeds, 81,920 steps per learner).
report: curves
tasks: [hopper]
seeds: [0, 1, 2]
set:
  - budget.env_steps_per_learner=81920
  - exploitation.start_steps=20480
methods:  # the population methods at M = 3; PPO/PPG train one learner
  - {name: ppg, config: "../mujoco/{task}-ppg.yaml"}
  - {name: pbt, config: "../mujoco/{task}-pbt.yaml", set: [population=3]}
  - {name: dvd, config: "../mujoco/{task}-dvd.yaml", set: [population=3]}
  - {name: dse_ucb, config: "../mujoco/{task}-dse-ucb.yaml", set: [population=3]}
  - {name: ddes, config: "../mujoco/{task}-ddes.yaml", set: [population=3]}
  - {name: pdo, config: "../mujoco/{task}-pdo.yaml", set: [population=3]}
