# A real, minutes-long experiment that exercises pdo report's rliable statistics on finished runs
# (issue 28): PPO, PBT and PDO on Pendulum-v1 from the smoke configs, 5 seeds (the IQM needs 4 or
# more to differ from the mean), 4,096 env steps per learner. About 10 minutes on 2 cores. It
# checks the report, not the paper: the paper has no Pendulum table.
name: pendulum-rliable-smoke
description: "PPO, PBT and PDO on Pendulum-v1 (smoke configs), 5 seeds, 4,096 env steps per learner: a check of the report's statistics on real runs, not of the paper."
report: table1
tasks: [pendulum]
seeds: [0, 1, 2, 3, 4]
set: [budget.env_steps_per_learner=4096]
methods:
  - {name: ppo, config: ../smoke/ppo-pendulum.yaml}
  - {name: pbt, config: ../smoke/pbt-pendulum.yaml}
  - {name: pdo, config: ../smoke/pdo-pendulum.yaml}
