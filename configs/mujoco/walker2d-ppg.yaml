# Single-learner PPG baseline.
extends: _base.yaml
run_id: walker2d-ppg
method: ppg
population: 1
diversity: {enabled: false}
exploitation: {enabled: false}
env: {id: Walker2d-v5}
