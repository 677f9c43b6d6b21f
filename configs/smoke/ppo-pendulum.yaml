# The smoke scale of pdo-pendulum.yaml with one PPO learner: no exploitation, no diversity phase.
extends: pdo-pendulum.yaml
run_id: smoke-ppo
method: ppo
population: 1
diversity: {enabled: false}
exploitation: {enabled: false}
