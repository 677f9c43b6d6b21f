# The smoke scale of pdo-pendulum.yaml with dvd: learners in the minibatch lockstep, no diversity phase.
extends: [pdo-pendulum.yaml, ../methods/dvd.yaml]
run_id: smoke-dvd
lockstep: {sample_size: 64, gather_timeout_s: 5, stale_s: 20}
