extends: [_base.yaml, ../methods/dse_ucb.yaml]
run_id: ant-dse-ucb
env: {id: Ant-v5}
