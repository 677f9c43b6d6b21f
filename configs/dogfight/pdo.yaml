extends: [_base.yaml, ../methods/pdo.yaml]
run_id: dogfight-pdo
