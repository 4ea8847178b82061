#!/bin/bash
# A precog run on a Slurm allocation: the coordinator on the first node, one worker on every node
# (the first too) using all of the node's CPUs; results and checkpoints on shared storage.
#
#   sbatch --nodes=8 --cpus-per-task=32 deploy/slurm/precog.sbatch
#   PRECOG_CONFIG=my-run.toml PRECOG_RESULTS=/shared/me/run-1 sbatch deploy/slurm/precog.sbatch
#
# Submit from the repository checkout (on shared storage, with `cargo build --release -p
# coordinator -p worker` done), or set PRECOG_HOME. Resubmitting the same job with the same
# PRECOG_RESULTS resumes the run from its checkpoint (deploy/coordinator-start.sh), so a run that
# hits the time limit continues where it stopped: `sbatch --dependency=afterany:JOBID ...`.
#
# Env (exported to the job by sbatch): PRECOG_HOME, PRECOG_BIN, PRECOG_CONFIG, PRECOG_RESULTS,
# PRECOG_PORT, PRECOG_TOKEN (a random one per job when unset).
#
#SBATCH --job-name=precog
#SBATCH --nodes=2
#SBATCH --ntasks-per-node=1
#SBATCH --cpus-per-task=8
#SBATCH --time=24:00:00
#SBATCH --output=precog-%j.out
#SBATCH --open-mode=append
set -euo pipefail

home="${PRECOG_HOME:-${SLURM_SUBMIT_DIR:-$PWD}}"
bin="${PRECOG_BIN:-$home/target/release}"
config="${PRECOG_CONFIG:-$home/deploy/run.toml}"
results="${PRECOG_RESULTS:-$home/precog-results/run}"
port="${PRECOG_PORT:-50051}"
threads="${SLURM_CPUS_PER_TASK:-1}"

log() { printf '%s precog.sbatch: %s\n' "$(date -u +%FT%TZ)" "$*" >&2; }

for exe in "$bin/coordinator" "$bin/worker" "$home/deploy/coordinator-start.sh"; do
    [[ -x "$exe" ]] || { log "missing $exe (set PRECOG_HOME / PRECOG_BIN)"; exit 2; }
done
[[ -f "$config" ]] || { log "missing run config $config (set PRECOG_CONFIG)"; exit 2; }
mkdir -p "$(dirname "$results")"

# One token per job unless given: workers get it through the environment srun exports, never on
# a command line where other users could read it.
if [[ -z "${PRECOG_TOKEN:-}" ]]; then
    PRECOG_TOKEN="$(od -An -N16 -tx1 /dev/urandom | tr -d ' \n')"
fi
export PRECOG_TOKEN PRECOG_RUN_DIR="$results" PATH="$bin:$PATH"

head_node="$(scontrol show hostnames "${SLURM_JOB_NODELIST:?not inside a Slurm job}" | head -n1)"
nodes="${SLURM_JOB_NUM_NODES:-1}"
log "coordinator on $head_node:$port, workers on $nodes node(s) x $threads thread(s), results in $results"

# The coordinator: one task on the first node; --overlap lets the worker step share its CPUs.
srun --nodes=1 --ntasks=1 --nodelist="$head_node" --cpus-per-task=1 --overlap \
    --kill-on-bad-exit=1 \
    "$home/deploy/coordinator-start.sh" --config "$config" \
    --listen "0.0.0.0:$port" --local-workers 0 &
coordinator=$!

# The workers: one per node with all its CPUs. They retry with backoff until the coordinator
# listens, and re-connect if it restarts.
srun --nodes="$nodes" --ntasks-per-node=1 --cpus-per-task="$threads" --overlap \
    worker --connect "$head_node:$port" --threads "$threads" &
workers=$!

# Slurm's own stop (scancel, time limit) reaches this script first: pass it on to both steps,
# so the workers hand back their tasks and the coordinator keeps its checkpoint.
# shellcheck disable=SC2317  # invoked by the trap
stop() {
    log "stopping"
    kill -TERM "$coordinator" "$workers" 2>/dev/null || true
}
trap stop TERM INT

# A trapped signal interrupts `wait`: wait until the step is gone, then fetch its exit status.
wait "$coordinator" || true
while kill -0 "$coordinator" 2>/dev/null; do
    wait "$coordinator" || true
done
status=0
wait "$coordinator" || status=$?
log "coordinator finished with status $status; stopping the workers"
kill -TERM "$workers" 2>/dev/null || true
wait "$workers" || true
exit "$status"
