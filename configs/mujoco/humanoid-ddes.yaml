# DDES (Hong et al. 2018), the paper's heuristic MuJoCo baseline: M = 5 independent PPG learners
# (the paper: "PPG for all parallel learners"; _base.yaml's PPG settings), each with the DDES term in
# its policy phase over its own 5 most recent policies (learner.ddes defaults: KL, distance-based
# alpha from 0.1 against delta 0.05); no diversity phase, no exploitation.
extends: _base.yaml
run_id: humanoid-ddes
method: ddes
learner: {algo: ddes, ddes: {base: ppg}}
diversity: {enabled: false}
exploitation: {enabled: false}
env: {id: Humanoid-v5, descriptor: humanoid_com_x_length}
