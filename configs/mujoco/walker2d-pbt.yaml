extends: [_base.yaml, ../methods/pbt.yaml]
run_id: walker2d-pbt
env: {id: Walker2d-v5}
