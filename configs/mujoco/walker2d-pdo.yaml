extends: [_base.yaml, ../methods/pdo.yaml]
run_id: walker2d-pdo
env: {id: Walker2d-v5}
