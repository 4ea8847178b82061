#!/usr/bin/env bash
# Build the images `precog-coordinator:TAG` and `precog-worker:TAG` from the host's release
# binaries, with no registry: the base is `precog-base:bookworm` from deploy/build-base.sh
# (built when missing) unless BASE_IMAGE names another one (e.g. debian:bookworm-slim).
#
#   deploy/build-images.sh            # cargo build --release, then both images
#   PRECOG_SKIP_CARGO=1 deploy/build-images.sh   # reuse target/release as it is
#
# Env: PRECOG_TAG (default latest), BASE_IMAGE, CARGO_TARGET_DIR, PRECOG_SKIP_CARGO,
#      PRECOG_BIN_DIR (where the binaries are; default target/release).
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/.." && pwd)"
tag="${PRECOG_TAG:-latest}"
base="${BASE_IMAGE:-precog-base:bookworm}"
bin_dir="${PRECOG_BIN_DIR:-${CARGO_TARGET_DIR:-$root/target}/release}"

log() { printf 'build-images: %s\n' "$*" >&2; }

if [[ "${PRECOG_SKIP_CARGO:-0}" != 1 ]]; then
    log "cargo build --release -p coordinator -p worker"
    (cd "$root" && cargo build --release --locked -p coordinator -p worker)
fi
for bin in coordinator worker; do
    [[ -x "$bin_dir/$bin" ]] || {
        log "missing $bin_dir/$bin (run cargo build --release -p coordinator -p worker)"
        exit 1
    }
done

if [[ "$base" == precog-base:* ]]; then
    PRECOG_BASE_IMAGE="$base" "$here/build-base.sh"
fi

# A tiny build context: only the two binaries, never the multi-gigabyte target/ folder.
work="$(mktemp -d "${TMPDIR:-/tmp}/precog-images.XXXXXX")"
trap 'rm -rf "$work"' EXIT
context="$work/context"
mkdir -p "$context/bin"
cp "$bin_dir/coordinator" "$bin_dir/worker" "$context/bin/"
cp "$here/Dockerfile" "$here/coordinator-start.sh" "$context/"

start=$(date +%s)
for target in coordinator worker; do
    log "docker build --target $target -t precog-$target:$tag (base $base)"
    docker build --quiet --build-arg "BASE_IMAGE=$base" --target "$target" \
        -t "precog-$target:$tag" "$context" >"$work/build.log" 2>&1 \
        || { cat "$work/build.log" >&2; exit 1; }
done
log "images built in $(($(date +%s) - start)) s"
