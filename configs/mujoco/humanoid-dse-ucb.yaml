extends: [_base.yaml, ../methods/dse_ucb.yaml]
run_id: humanoid-dse-ucb
env: {id: Humanoid-v5, descriptor: humanoid_com_x_length}
