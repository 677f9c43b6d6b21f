#!/bin/bash
# One PDO run across the nodes of one Slurm job: the coordinator (the run's router, the archive and
# the diversifier) on the first node, and on every node after it one `pdo router` peered with the
# coordinator's and LEARNERS_PER_NODE learners that reach the run through it (deploy/slurm/README.md).
#
#   sbatch --nodes=3 deploy/slurm/pdo-run.sbatch configs/dogfight/pdo.yaml /shared/runs/df-pdo 2
#   DRY_RUN=1 SLURM_JOB_NODELIST='node[01-03]' bash deploy/slurm/pdo-run.sbatch CONFIG RUN_DIR 2   # print the steps
#   (away from a cluster, PDO_NODES='node01 node02 node03' instead of SLURM_JOB_NODELIST)
#
# RUN_DIR must be on a filesystem every node sees: the coordinator writes the run's credentials
# there (RUN_DIR/access/, mode 0700, files 0600: nothing world-readable), and every router and
# worker logs in with them; the learners write their checkpoints there as on one host. The
# config's population should be (nodes - 1) x LEARNERS_PER_NODE (one node: LEARNERS_PER_NODE).
#
#SBATCH --job-name=pdo-run
#SBATCH --nodes=2
#SBATCH --ntasks-per-node=1
#SBATCH --cpus-per-task=16
#SBATCH --time=08:00:00
#SBATCH --signal=B:TERM@180
set -euo pipefail

CONFIG=${1:?usage: sbatch pdo-run.sbatch CONFIG RUN_DIR [LEARNERS_PER_NODE]}
RUN_DIR=${2:?usage: sbatch pdo-run.sbatch CONFIG RUN_DIR [LEARNERS_PER_NODE]}
PER_NODE=${3:-4}
PDO=${PDO:-pdo}              # the pdo of a virtual environment every node sees
PORT=${PDO_PORT:-7447}       # the coordinator's router, on the first node
NODE_PORT=${PDO_NODE_PORT:-$((PORT + 1))}   # each other node's router, for its own workers only
EXTRA=${PDO_SET:-}           # more --set overrides for the coordinator, e.g. "--set budget.env_steps_per_learner=1e6"

if [ -n "${PDO_NODES:-}" ]; then read -r -a NODES <<< "$PDO_NODES"   # a dry run away from a cluster
else mapfile -t NODES < <(scontrol show hostnames "$SLURM_JOB_NODELIST"); fi
HEAD=${NODES[0]}
WORKERS=("${NODES[@]:1}")
if [ ${#WORKERS[@]} -eq 0 ]; then WORKERS=("$HEAD"); fi   # one node: the workers' step beside the coordinator's

run() {  # a job step in the background, or with DRY_RUN=1 the command it would be
  if [ -z "${DRY_RUN:-}" ]; then "$@" & return; fi
  local last=${*: -1}
  if [[ $last == *$'\n'* ]]; then printf '%q ' "${@:1:$#-1}"; printf "'%s'\n" "$last"
  else printf '%q ' "$@"; echo; fi
}

umask 077
# step 0: the coordinator and its router; workers of other hosts log in with RUN_DIR's credentials
run srun --nodes=1 --ntasks=1 --overlap -w "$HEAD" "$PDO" run "$CONFIG" --run-dir "$RUN_DIR" \
  --no-local-learners --shared-run-dir --set "zenoh.listen=[tcp/0.0.0.0:$PORT]" --set logging.progress=false $EXTRA
COORDINATOR=${!:-}
# steps 1..: a router per node, peered with the coordinator's, and the node's learners through it;
# the workers exit when the run ends, then the router does
for node in "${WORKERS[@]}"; do
  run srun --nodes=1 --ntasks=1 --overlap -w "$node" bash -c "
    '$PDO' router --listen tcp/127.0.0.1:$NODE_PORT --connect tcp/$HEAD:$PORT --shared-run-dir '$RUN_DIR' &
    router=\$!
    workers=()
    for _ in \$(seq $PER_NODE); do
      '$PDO' worker --connect tcp/127.0.0.1:$NODE_PORT --role learner --shared-run-dir '$RUN_DIR' --wait 300 &
      workers+=(\$!)
    done
    status=0
    for worker in \"\${workers[@]}\"; do wait \$worker || status=\$?; done
    kill \$router; wait \$router || true
    exit \$status"
done
if [ -n "${DRY_RUN:-}" ]; then exit 0; fi
wait "$COORDINATOR"   # the run's status: the job's
status=$?
wait || true
exit $status
