extends: [_base.yaml, ../methods/dvd.yaml]
run_id: walker2d-dvd
env: {id: Walker2d-v5}
