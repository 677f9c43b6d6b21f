extends: [_base.yaml, ../methods/pbt.yaml]
run_id: dogfight-pbt
