extends: [_base.yaml, ../methods/edo_cs.yaml]
run_id: dogfight-edo-cs
