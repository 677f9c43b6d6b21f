extends: [_base.yaml, ../methods/dvd.yaml]
run_id: hopper-dvd
env: {id: Hopper-v5}
