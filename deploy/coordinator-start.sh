#!/bin/sh
# precog-coordinator-start: the coordinator container's entrypoint.
# Starts a new run in PRECOG_RUN_DIR (default /data/run), or, when that folder already holds a
# run (its manifest.json), resumes it from its checkpoint, so that a restarted container (or pod,
# or Slurm requeue) continues the same run instead of starting over or failing.
#   precog-coordinator-start [coordinator run flags...]
# On resume the run's own config is used and `--config FILE` is dropped; the other flags
# (--listen, --local-workers, --token, --metrics, ...) are passed as given.
#
# PRECOG_HOLD_WHEN_DONE=1 (Kubernetes, where a container that exits is restarted): after the run
# completes, mark the folder (.precog-complete) and stay up idle so the results on the volume
# can be copied out; a restarted container then holds again instead of touching the run.
set -eu

out="${PRECOG_RUN_DIR:-/data/run}"
hold="${PRECOG_HOLD_WHEN_DONE:-0}"
marker="$out/.precog-complete"

hold_forever() {
    echo "precog-coordinator-start: the run in $out is complete; holding (results stay on the volume)" >&2
    exec sleep infinity
}

# Run the coordinator; with hold mode, as a child whose success is recorded, else in its place.
launch() {
    if [ "$hold" != 1 ]; then
        exec coordinator "$@"
    fi
    coordinator "$@" &
    child=$!
    trap 'kill -TERM "$child" 2>/dev/null || true' TERM INT
    # A trapped signal interrupts `wait`; wait until the coordinator is gone, then ask once more
    # for its own exit status (the shell keeps it for a known child).
    wait "$child" || true
    while kill -0 "$child" 2>/dev/null; do
        wait "$child" || true
    done
    status=0
    wait "$child" || status=$?
    trap - TERM INT
    if [ "$status" -ne 0 ]; then
        exit "$status"
    fi
    touch "$marker"
    hold_forever
}

if [ "$hold" = 1 ] && [ -f "$marker" ]; then
    hold_forever
fi

if [ -f "$out/manifest.json" ]; then
    echo "precog-coordinator-start: resuming the run in $out" >&2
    # Rebuild "$@" without `--config FILE` / `--config=FILE`.
    n=$#
    skip=0
    while [ "$n" -gt 0 ]; do
        arg="$1"
        shift
        n=$((n - 1))
        if [ "$skip" = 1 ]; then
            skip=0
        elif [ "$arg" = "--config" ]; then
            skip=1
        else
            case "$arg" in
                --config=*) ;;
                *) set -- "$@" "$arg" ;;
            esac
        fi
    done
    launch --resume "$out" "$@"
fi

echo "precog-coordinator-start: starting a new run in $out" >&2
launch run --out "$out" "$@"
