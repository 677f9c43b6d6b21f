# DDES (Hong et al. 2018), the paper's heuristic MuJoCo baseline: M = 5 independent PPO learners,
# each with the DDES term over its own 5 most recent policies (learner.ddes defaults: KL,
# distance-based alpha from 0.1 against delta 0.05); no diversity phase, no exploitation.
extends: _base.yaml
run_id: ant-ddes
method: ddes
learner: {algo: ddes}
diversity: {enabled: false}
exploitation: {enabled: false}
env: {id: Ant-v5}
