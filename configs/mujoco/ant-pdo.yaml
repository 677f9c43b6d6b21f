extends: [_base.yaml, ../methods/pdo.yaml]
run_id: ant-pdo
env: {id: Ant-v5}
