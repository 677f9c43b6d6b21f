extends: [_base.yaml, ../methods/dvd.yaml]
run_id: humanoid-dvd
env: {id: Humanoid-v5, descriptor: humanoid_com_x_length}
