extends: [_base.yaml, ../methods/dvd.yaml]
run_id: ant-dvd
env: {id: Ant-v5}
