# Single-learner PPG baseline.
extends: _base.yaml
run_id: ant-ppg
method: ppg
population: 1
diversity: {enabled: false}
exploitation: {enabled: false}
env: {id: Ant-v5}
