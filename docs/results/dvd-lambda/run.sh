#!/bin/bash
cd "$(dirname "$0")/../../.."
port=17810
for norm in per_state pooled; do for lam in 0.5 0.0; do for seed in 0 1; do
  port=$((port+1))
  d=runs/i25/dvd-$norm-lam$lam-s$seed
  [ -f $d/summary.json ] && continue
  timeout 900 .venv/bin/pdo run configs/smoke/dvd-pendulum.yaml --run-dir $d --set "bandit.arms=[$lam]" \
    --set diversity.normalization=$norm --set seed=$seed --set budget.env_steps_per_learner=16384 \
    --set "zenoh.listen=[tcp/127.0.0.1:$port]" --set logging.progress=false > $d.log 2>&1
  echo "$d rc=$?"
done; done; done
