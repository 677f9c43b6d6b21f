# The smoke scale of pdo-pendulum.yaml with dse_ucb: learners in the minibatch lockstep, no diversity phase.
extends: [pdo-pendulum.yaml, ../methods/dse_ucb.yaml]
run_id: smoke-dse-ucb
lockstep: {sample_size: 64, gather_timeout_s: 5, stale_s: 20}
