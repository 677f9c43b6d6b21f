extends: [_base.yaml, ../methods/dvd.yaml]
run_id: dogfight-dvd
