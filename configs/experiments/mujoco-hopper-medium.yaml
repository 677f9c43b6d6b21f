# The MuJoCo curves on Hopper at a budget where the phases matter (issue 26): M = 3 (the paper: 5),
# 3 seeds, 532,480 env steps per learner (the paper: 1e6).
# Sizing: a PPG iteration is 16 x 128 = 2,048 steps and the paper's 10 iterations between
# evaluations make a round of 20,480 steps, so a learner runs 26 rounds after its first
# evaluation. Exploitation and the diversity phases start at 102,400 steps (about a fifth of the
# budget, as the public code's 2e5 of 1e6), the round at which the slowest learner has 102,400
# steps. Rounds 1..26 (at 0, 20,480, ..., 512,000 steps; a learner at its budget evaluates once
# more but holds no round), so rounds 6..26: 21 diversity phases per PDO run (at least 20, issue
# 26; measured: seed 0 had 21), and as many exploitations in every population method.
# Compute, from the per-core rates of docs/experiments.md (PPG 1,330 steps/s, the lockstep methods
# at 0.67 of it) plus evaluations: about 7 core-hours, 3.5-4 h on the 2-core machine; the runner
# resumes without repeating finished runs, so it may span sessions.
name: mujoco-hopper-medium
description: >-
  The MuJoCo curves on Hopper at 532,480 steps per learner: M = 3, 3 seeds, 21 diversity phases per PDO run.
report: curves
tasks: [hopper]
seeds: [0, 1, 2]
set:
  - budget.env_steps_per_learner=532480
  - exploitation.start_steps=102400
methods:  # the population methods at M = 3; PPG trains one learner
  - {name: ppg, config: "../mujoco/{task}-ppg.yaml"}
  - {name: pbt, config: "../mujoco/{task}-pbt.yaml", set: [population=3]}
  - {name: dvd, config: "../mujoco/{task}-dvd.yaml", set: [population=3]}
  - {name: dse_ucb, config: "../mujoco/{task}-dse-ucb.yaml", set: [population=3]}
  - {name: ddes, config: "../mujoco/{task}-ddes.yaml", set: [population=3]}
  - {name: pdo, config: "../mujoco/{task}-pdo.yaml", set: [population=3]}
