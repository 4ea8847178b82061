#!/usr/bin/env bash
# CI test of everything under deploy/ (called by .ci/run; runnable by hand from anywhere):
#   1. k8s manifests against the Kubernetes schemas (kubernetes-validate from PyPI, strict);
#   2. the Slurm script: bash -n, shellcheck, and a real run of it on this host with stand-in
#      `srun`/`scontrol` (two "nodes" on localhost), compared with an embedded run;
#   3. the compose cluster: base image, images, a small run on 1 coordinator + 2 workers, one
#      worker container killed mid-run and replaced, another worker's process crashed (its restart
#      policy brings it back), and the results compared byte for byte (all but timings.csv and
#      run.json) with the same run on embedded workers on the host.
# A part whose tool is missing here (no Docker engine, no PyPI) is skipped with a clear message.
#
# Env: PRECOG_CI_PROFILE (dev|release; default dev, reusing the binaries `cargo test` built),
#      PRECOG_CI_BIN_DIR (use these binaries, build nothing), PRECOG_CI_KEEP=1 (keep the work
#      folder), PRECOG_CI_PARTS (default "k8s slurm compose").
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/.." && pwd)"
profile="${PRECOG_CI_PROFILE:-dev}"
parts="${PRECOG_CI_PARTS:-k8s slurm compose}"
case "$profile" in
    dev) bin_dir="${CARGO_TARGET_DIR:-$root/target}/debug" ;;
    release) bin_dir="${CARGO_TARGET_DIR:-$root/target}/release" ;;
    *) echo "deploy-ci: PRECOG_CI_PROFILE must be dev or release, not '$profile'" >&2; exit 2 ;;
esac
bin_dir="${PRECOG_CI_BIN_DIR:-$bin_dir}"

passed=0
failed=0
skipped=0
work="$(mktemp -d "${TMPDIR:-/tmp}/precog-deploy-ci.XXXXXX")"
chmod 755 "$work"
compose_project=""
compose_cmd=()
compose_file="$here/docker-compose.yml"
background_pids=()

log() { printf 'deploy-ci: %s\n' "$*" >&2; }
pass() { passed=$((passed + 1)); log "PASS $*"; }
fail() { failed=$((failed + 1)); log "FAIL $*"; }
skip() { skipped=$((skipped + 1)); log "SKIP $*"; }
now() { date +%s; }

# The small run every part performs: both methods, 2 trials each, 3 generations, short episodes.
cat >"$work/run.toml" <<'EOF'
trials = 2
method = "both"
generations = 3
population = 6
seed = 7
preset = "paper"
regression = "fast"
steps = 400
EOF
chmod 644 "$work/run.toml"

compose() { "${compose_cmd[@]}" -p "$compose_project" -f "$compose_file" "$@"; }

cleanup() {
    local pid
    for pid in "${background_pids[@]}"; do
        kill -TERM "$pid" 2>/dev/null || true
    done
    if [[ -n "$compose_project" ]]; then
        compose logs --no-color >"$work/compose.log" 2>&1 || true
        compose down --volumes --remove-orphans --timeout 10 >/dev/null 2>&1 || true
    fi
    if [[ "${PRECOG_CI_KEEP:-0}" == 1 ]]; then
        log "work folder kept: $work"
    else
        rm -rf "$work"
    fi
}
trap cleanup EXIT

# Result files of two runs, equal byte for byte except the wall-clock ones.
compare_runs() {
    local a="$1" b="$2" what="$3"
    if [[ ! -f "$a/manifest.json" || ! -f "$b/manifest.json" ]]; then
        fail "$what: a run folder has no manifest.json ($a, $b)"
        return 1
    fi
    local n
    n="$(find "$a" -type f ! -name timings.csv ! -name timings.digest.json ! -name run.json ! -path "$a/report/*" | wc -l)"
    # manifest.json is compared without its provenance (host, command line, build).
    local strip='import json, sys; d = json.load(open(sys.argv[1])); d.pop("provenance", None); print(json.dumps(d, sort_keys=True))'
    if ! diff <(python3 -c "$strip" "$a/manifest.json") <(python3 -c "$strip" "$b/manifest.json") >"$work/diff.txt" 2>&1; then
        fail "$what: manifest.json differs from the embedded run's (provenance aside):"
        head -n 40 "$work/diff.txt" >&2
        return 1
    fi
    if diff -r --exclude=timings.csv --exclude=timings.digest.json --exclude=run.json --exclude=report --exclude=manifest.json "$a" "$b" >"$work/diff.txt" 2>&1; then
        pass "$what: $n result files byte-identical to the embedded run"
    else
        fail "$what: results differ from the embedded run:"
        head -n 40 "$work/diff.txt" >&2
        return 1
    fi
}

# The reference: the same run on embedded worker threads on the host.
embedded_run() {
    if [[ -f "$work/embedded/manifest.json" ]]; then
        return 0
    fi
    log "embedded reference run on the host (2 local workers)"
    local start
    start=$(now)
    "$bin_dir/coordinator" run --config "$work/run.toml" --out "$work/embedded" \
        --local-workers 2 >"$work/embedded.log" 2>&1 || {
        tail -n 30 "$work/embedded.log" >&2
        return 1
    }
    log "embedded run took $(($(now) - start)) s"
}

build_binaries() {
    [[ -z "${PRECOG_CI_BIN_DIR:-}" ]] || return 0
    local flags=()
    [[ "$profile" == release ]] && flags=(--release)
    log "cargo build ${flags[*]} -p coordinator -p worker"
    (cd "$root" && cargo build --quiet "${flags[@]}" -p coordinator -p worker)
}

part_k8s() {
    local venv="$work/venv" validator
    validator="$(command -v kubernetes-validate || true)"
    if [[ -z "$validator" ]]; then
        if python3 -m venv "$venv" >/dev/null 2>&1 \
            && "$venv/bin/pip" install --quiet kubernetes-validate >"$work/pip.log" 2>&1; then
            validator="$venv/bin/kubernetes-validate"
        else
            skip "k8s: kubernetes-validate could not be installed from PyPI ($(tail -n 1 "$work/pip.log" 2>/dev/null))"
            return 0
        fi
    fi
    local manifests=()
    local f
    for f in "$here"/k8s/*.yaml; do
        [[ "$(basename "$f")" == kustomization.yaml ]] || manifests+=("$f")
    done
    if "$validator" --strict "${manifests[@]}" >"$work/k8s.log" 2>&1; then
        pass "k8s: ${#manifests[@]} manifests valid against the Kubernetes schemas ($("$validator" --version))"
    else
        fail "k8s: schema validation"
        cat "$work/k8s.log" >&2
    fi
    # The kustomization lists every manifest but the token Secret (created by the user), and
    # every file it lists exists.
    local listed expected
    listed="$(sed -n 's/^  - \([a-z-]*\.yaml\)$/\1/p' "$here/k8s/kustomization.yaml" | sort)"
    expected="$(for f in "${manifests[@]}"; do basename "$f"; done | grep -vx secret.yaml | sort)"
    if [[ "$listed" == "$expected" ]]; then
        pass "k8s: kustomization.yaml lists every manifest but secret.yaml"
    else
        fail "k8s: kustomization.yaml lists [${listed//$'\n'/ }], expected [${expected//$'\n'/ }]"
    fi
}

part_slurm() {
    local script="$here/slurm/precog.sbatch"
    if bash -n "$script"; then pass "slurm: bash -n"; else fail "slurm: bash -n"; fi
    if ! command -v shellcheck >/dev/null 2>&1 && [[ "$(id -u)" == 0 ]]; then
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq shellcheck >/dev/null 2>&1 \
            || { apt-get update -qq >/dev/null 2>&1 \
                && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq shellcheck >/dev/null 2>&1; } \
            || true
    fi
    if command -v shellcheck >/dev/null 2>&1; then
        if shellcheck "$script" "$here"/*.sh; then
            pass "slurm: shellcheck of the sbatch and deploy scripts"
        else
            fail "slurm: shellcheck"
        fi
    else
        skip "slurm: shellcheck is not installed and could not be installed"
    fi

    # A real run of the sbatch script, with stand-ins for Slurm's commands: two "nodes" that are
    # both this host, so the script's own logic (coordinator on the first node, a worker per
    # node, stop the workers when the run ends) runs the real binaries.
    local shim="$work/slurm-bin"
    mkdir -p "$shim"
    cat >"$shim/scontrol" <<'EOF'
#!/bin/sh
# Stand-in for `scontrol show hostnames LIST`: every node of the test allocation is localhost.
[ "$1 $2" = "show hostnames" ] || { echo "scontrol stand-in: unsupported: $*" >&2; exit 2; }
i=0
while [ "$i" -lt "${SLURM_JOB_NUM_NODES:-1}" ]; do echo localhost; i=$((i + 1)); done
EOF
    cat >"$shim/srun" <<'EOF'
#!/bin/bash
# Stand-in for srun: starts the command once per node (--nodes x --ntasks-per-node, or --ntasks)
# on this host, passes SIGTERM on to the tasks, and exits with the first failing task's status.
set -u
nodes=1 per_node=1 ntasks=""
while [[ $# -gt 0 && "$1" == -* ]]; do
    case "$1" in
        --nodes=*) nodes="${1#*=}" ;;
        --ntasks-per-node=*) per_node="${1#*=}" ;;
        --ntasks=*) ntasks="${1#*=}" ;;
        --*=*|--overlap|--kill-on-bad-exit*) ;;
        *) echo "srun stand-in: unsupported option $1" >&2; exit 2 ;;
    esac
    shift
done
n="${ntasks:-$((nodes * per_node))}"
pids=()
for ((i = 0; i < n; i++)); do
    SLURM_PROCID="$i" "$@" &
    pids+=($!)
done
trap 'kill -TERM "${pids[@]}" 2>/dev/null' TERM INT
status=0
for pid in "${pids[@]}"; do
    while kill -0 "$pid" 2>/dev/null; do wait "$pid"; done
    s=0; wait "$pid" || s=$?
    [[ "$status" == 0 ]] && status="$s"
done
exit "$status"
EOF
    chmod +x "$shim/scontrol" "$shim/srun"

    build_binaries
    local port
    port="$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
    log "slurm: sbatch script with 2 stand-in nodes on localhost:$port"
    local start
    start=$(now)
    if PATH="$shim:$PATH" SLURM_JOB_NODELIST="node[1-2]" SLURM_JOB_NUM_NODES=2 \
        SLURM_CPUS_PER_TASK=1 SLURM_SUBMIT_DIR="$root" PRECOG_BIN="$bin_dir" \
        PRECOG_CONFIG="$work/run.toml" PRECOG_RESULTS="$work/slurm/run" PRECOG_PORT="$port" \
        timeout 900 bash "$script" >"$work/slurm.log" 2>&1; then
        log "slurm: the run took $(($(now) - start)) s"
        embedded_run && compare_runs "$work/slurm/run" "$work/embedded" "slurm"
    else
        fail "slurm: the sbatch script failed"
        tail -n 40 "$work/slurm.log" >&2
    fi
}

# Containers of one compose service, oldest first.
service_containers() {
    docker ps --all --quiet \
        --filter "label=com.docker.compose.project=$compose_project" \
        --filter "label=com.docker.compose.service=$1" | tac
}

# Has the cluster's run got past its first generation (so that work remains to be lost)?
run_in_progress() {
    local f
    for f in "$work"/compose/run/*/trial-*/generations.csv; do
        [[ -f "$f" ]] && awk -F, 'NR > 1 && $1 >= 1 {found = 1} END {exit !found}' "$f" && return 0
    done
    return 1
}

part_compose() {
    compose_cmd=()
    if docker compose version >/dev/null 2>&1; then
        compose_cmd=(docker compose)
    elif command -v docker-compose >/dev/null 2>&1; then
        compose_cmd=(docker-compose)
    else
        skip "compose: neither \`docker compose\` nor docker-compose is installed"
        return 0
    fi
    # The file itself, with and without the token (which must be required).
    if PRECOG_TOKEN=x "${compose_cmd[@]}" -f "$compose_file" config --quiet; then
        pass "compose: docker-compose.yml is valid"
    else
        fail "compose: docker-compose.yml is invalid"
    fi
    if (unset PRECOG_TOKEN; "${compose_cmd[@]}" -f "$compose_file" config --quiet) >/dev/null 2>&1; then
        fail "compose: docker-compose.yml accepts a missing PRECOG_TOKEN"
    else
        pass "compose: docker-compose.yml refuses to start without PRECOG_TOKEN"
    fi
    if ! command -v docker >/dev/null 2>&1 || ! docker info >/dev/null 2>&1; then
        skip "compose: no Docker engine answers here (docker info failed); the cluster test needs one"
        return 0
    fi

    local start
    start=$(now)
    "$here/build-base.sh"
    log "base image ready after $(($(now) - start)) s"
    build_binaries
    start=$(now)
    PRECOG_TAG=ci PRECOG_SKIP_CARGO=1 PRECOG_BIN_DIR="$bin_dir" "$here/build-images.sh"
    log "images built in $(($(now) - start)) s"

    mkdir -p "$work/compose"
    export PRECOG_TAG=ci PRECOG_CONFIG="$work/run.toml" PRECOG_RESULTS="$work/compose"
    export PRECOG_PUBLISH="127.0.0.1:" PRECOG_WORKER_THREADS=1
    PRECOG_TOKEN="ci-$(od -An -N8 -tx1 /dev/urandom | tr -d ' \n')"
    export PRECOG_TOKEN
    # The images run as uid 10001; give it the results folder (or run as ourselves if we can't).
    if ! chown 10001:10001 "$work/compose" 2>/dev/null; then
        PRECOG_UID="$(id -u)"
        PRECOG_GID="$(id -g)"
        export PRECOG_UID PRECOG_GID
    fi
    compose_project="precogci$$"

    start=$(now)
    compose up -d --scale worker=2 >"$work/compose-up.log" 2>&1 || {
        fail "compose: up"
        cat "$work/compose-up.log" >&2
        return 0
    }
    local coordinator
    coordinator="$(service_containers coordinator)"
    log "cluster up: coordinator + 2 workers (project $compose_project)"

    # Mid-run: after the first generation is on disk, while the workers hold leased tasks.
    local deadline=$(($(now) + 600))
    until run_in_progress; do
        if [[ "$(docker inspect -f '{{.State.Running}}' "$coordinator")" != true ]]; then
            fail "compose: the coordinator stopped before a worker could be killed mid-run (run too short?)"
            compose logs --no-color --tail 30 >&2 || true
            return 0
        fi
        if (($(now) > deadline)); then
            fail "compose: no generation finished within 600 s"
            compose logs --no-color --tail 30 >&2 || true
            return 0
        fi
        sleep 0.5
    done
    local workers victim crashed
    mapfile -t workers < <(service_containers worker)
    victim="${workers[0]}"
    crashed="${workers[1]}"
    docker kill --signal KILL "$victim" >/dev/null
    docker rm "$victim" >/dev/null
    log "killed and removed worker container ${victim:0:12} mid-run"
    # A crash inside the other worker: SIGKILL its process (tini's child) from the host; the
    # restart policy (on-failure) must bring the container back.
    local init_pid worker_pid
    init_pid="$(docker inspect -f '{{.State.Pid}}' "$crashed")"
    worker_pid="$(pgrep -P "$init_pid" | head -n1 || true)"
    if [[ -n "$worker_pid" ]]; then
        kill -KILL "$worker_pid"
        log "crashed the worker process in ${crashed:0:12} (host pid $worker_pid)"
    fi
    compose up -d --no-recreate --scale worker=2 >>"$work/compose-up.log" 2>&1
    log "started a replacement worker container"

    local status
    status="$(timeout 900 docker wait "$coordinator" || echo timeout)"
    log "cluster run took $(($(now) - start)) s; coordinator exit status $status"
    if [[ "$status" != 0 ]]; then
        fail "compose: the coordinator exited with status $status"
        compose logs --no-color --tail 40 >&2 || true
        return 0
    fi
    if [[ -n "$worker_pid" ]]; then
        local restarts
        restarts="$(docker inspect -f '{{.RestartCount}}' "$crashed")"
        if ((restarts >= 1)); then
            pass "compose: the crashed worker container was restarted by its policy ($restarts restart(s))"
        else
            fail "compose: the crashed worker container was not restarted (RestartCount $restarts)"
        fi
    else
        fail "compose: found no worker process to crash in ${crashed:0:12}"
    fi
    embedded_run && compare_runs "$work/compose/run" "$work/embedded" "compose"
}

total_start=$(now)
for part in $parts; do
    case "$part" in
        k8s) part_k8s ;;
        slurm) part_slurm ;;
        compose) part_compose ;;
        *) fail "unknown part '$part' in PRECOG_CI_PARTS" ;;
    esac
done
log "done in $(($(now) - total_start)) s"
echo "deploy: $passed passed, $failed failed, $skipped skipped"
[[ "$failed" == 0 ]]
