# PDO with the second archive of the paper: a fitness priority queue, no behaviour descriptor.
extends: [_base.yaml, ../methods/pdo.yaml]
run_id: dogfight-pdo-priority
archive: {kind: priority, capacity: 10, qd_offset: -2001.0, fitness_bounds: [-2001.0, 1001.0]}  # replaces _base's whole
