extends: [_base.yaml, ../methods/dse_ucb.yaml]
run_id: hopper-dse-ucb
env: {id: Hopper-v5}
