extends: [_base.yaml, ../methods/pbt.yaml]
run_id: hopper-pbt
env: {id: Hopper-v5}
