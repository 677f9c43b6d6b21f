# Single-learner PPG baseline.
extends: _base.yaml
run_id: humanoid-ppg
method: ppg
population: 1
diversity: {enabled: false}
exploitation: {enabled: false}
env: {id: Humanoid-v5, descriptor: humanoid_com_x_length}
