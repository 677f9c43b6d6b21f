extends: [_base.yaml, ../methods/pdo.yaml]
run_id: hopper-pdo
env: {id: Hopper-v5}
