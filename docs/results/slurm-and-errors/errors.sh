#!/bin/bash
# Issue 28 item 2: each error message as a user sees it. $1: a venv's bin folder; $2: a scratch folder (emptied).
BIN=$1; S=$2; rm -rf $S; mkdir -p $S; cd $(dirname $BIN)/..
PORT=7461
$BIN/pdo run configs/smoke/pdo-pendulum.yaml --run-dir $S/run --set "zenoh.listen=[tcp/127.0.0.1:$PORT]" \
  --set budget.env_steps_per_learner=200000 > $S/run.log 2>&1 &
RUN=$!
for i in $(seq 60); do [ -f $S/run/access/credentials.json ] && grep -q "round\|learner" $S/run.log && break; sleep 2; done
sleep 15
show() { echo "\$ $*"; "$@" > $S/out 2> $S/err; rc=$?; echo "[stdout: $(wc -l < $S/out) lines] [stderr: $(wc -l < $S/err) lines, exit $rc]"; tail -n 6 $S/err | cut -c1-400; echo; }
show $BIN/pdo status --connect tcp/127.0.0.1:$PORT
show $BIN/pdo run configs/smoke/pdo-pendulum.yaml --run-dir $S/run2 --set "zenoh.listen=[tcp/127.0.0.1:$PORT]"
show $BIN/pdo status --connect tcp/127.0.0.1:$PORT --run-dir $S/run --run-id nope
show $BIN/pdo status --connect tcp/127.0.0.1:$PORT --run-dir $S
show $BIN/pdo run $S/nofile.yaml
show $BIN/pdo status --connect tcp/127.0.0.1:$((PORT+1))
kill -INT $RUN; wait $RUN
