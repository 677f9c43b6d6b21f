extends: [_base.yaml, ../methods/pdo.yaml]
run_id: humanoid-pdo
env: {id: Humanoid-v5, descriptor: humanoid_com_x_length}
