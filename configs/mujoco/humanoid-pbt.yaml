extends: [_base.yaml, ../methods/pbt.yaml]
run_id: humanoid-pbt
env: {id: Humanoid-v5, descriptor: humanoid_com_x_length}
