# The smoke scale of pdo-pendulum.yaml with edo_cs: learners in the minibatch lockstep, no diversity phase.
extends: [pdo-pendulum.yaml, ../methods/edo_cs.yaml]
run_id: smoke-edo-cs
lockstep: {sample_size: 64, gather_timeout_s: 5, stale_s: 20}
