extends: [_base.yaml, ../methods/pbt.yaml]
run_id: ant-pbt
env: {id: Ant-v5}
