#!/bin/bash
# The same comparison on Hopper (3 action dimensions, where the pooled term was measured to vanish):
# configs/mujoco/hopper-dvd.yaml at M = 2, lambda fixed at 0.5 or 0, per_state or pooled, 2 seeds. An evaluation
# (a bandit round) every 2 iterations: lambda is 0 until the second round, so 4 of the 5 rounds train at lambda.
cd "$(dirname "$0")/../../.."
port=17830
for norm in per_state pooled; do for lam in 0.5 0.0; do for seed in 0 1; do
  port=$((port+1))
  d=runs/i25/dvd-hopper-$norm-lam$lam-s$seed
  [ -f $d/summary.json ] && continue
  timeout 900 .venv/bin/pdo run configs/mujoco/hopper-dvd.yaml --run-dir $d --set population=2 --set "bandit.arms=[$lam]" \
    --set diversity.normalization=$norm --set seed=$seed --set budget.env_steps_per_learner=20480 --set learner.eval_interval=2 \
    --set "zenoh.listen=[tcp/127.0.0.1:$port]" --set logging.progress=false > $d.log 2>&1
  echo "$d rc=$?"
done; done; done
