extends: [_base.yaml, ../methods/dse_ucb.yaml]
run_id: dogfight-dse-ucb
