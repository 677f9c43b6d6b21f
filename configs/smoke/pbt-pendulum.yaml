# The smoke scale of pdo-pendulum.yaml with PBT: PDO's exploitation, no diversity phase.
extends: [pdo-pendulum.yaml, ../methods/pbt.yaml]
run_id: smoke-pbt
