extends: [_base.yaml, ../methods/dse_ucb.yaml]
run_id: walker2d-dse-ucb
env: {id: Walker2d-v5}
