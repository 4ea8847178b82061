#!/usr/bin/env bash
# Build the local base image `precog-base:bookworm` without any container registry:
# `debootstrap --variant=minbase bookworm` into a temporary folder, then `docker import`.
#
# Idempotent: does nothing when the image already exists (set PRECOG_REBUILD_BASE=1 to force).
# Needs root (debootstrap chroots) and the Debian mirror the host's apt uses (or
# PRECOG_DEBIAN_MIRROR). Installs debootstrap with apt-get when it is missing.
#
# With internet access you do not need this script: build the images with
# `--build-arg BASE_IMAGE=debian:bookworm-slim` instead (see docs/deploy.md).
set -euo pipefail

IMAGE="${PRECOG_BASE_IMAGE:-precog-base:bookworm}"
SUITE="${PRECOG_DEBIAN_SUITE:-bookworm}"
# tini is PID 1 in the containers: it forwards SIGTERM to the binary and reaps zombies.
INCLUDE="${PRECOG_BASE_INCLUDE:-tini}"

log() { printf 'build-base: %s\n' "$*" >&2; }

if [[ "${PRECOG_REBUILD_BASE:-0}" != 1 ]] && docker image inspect "$IMAGE" >/dev/null 2>&1; then
    log "$IMAGE already exists; skipping (PRECOG_REBUILD_BASE=1 to rebuild)"
    exit 0
fi

# The mirror the host already uses: deb822 `URIs:` lines first, then one-line `deb` entries.
find_mirror() {
    local uri
    uri="$(grep -hs '^URIs:' /etc/apt/sources.list.d/*.sources 2>/dev/null \
        | awk '{print $2}' | grep -v -- '-security' | head -n1 || true)"
    if [[ -z "$uri" ]]; then
        uri="$(grep -hs '^deb ' /etc/apt/sources.list /etc/apt/sources.list.d/*.list 2>/dev/null \
            | grep -v -- '-security' | grep -E " ${SUITE}( |$)" \
            | awk '{for (i = 2; i <= NF; i++) if ($i ~ /^(https?|file):/) {print $i; exit}}' \
            | head -n1 || true)"
    fi
    printf '%s\n' "${uri:-http://deb.debian.org/debian}"
}
MIRROR="${PRECOG_DEBIAN_MIRROR:-$(find_mirror)}"

if ! command -v debootstrap >/dev/null 2>&1; then
    log "installing debootstrap with apt-get"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq debootstrap >/dev/null
fi

ROOTFS="$(mktemp -d "${TMPDIR:-/var/tmp}/precog-base.XXXXXX")"
cleanup() { rm -rf --one-file-system "$ROOTFS"; }
trap cleanup EXIT

log "debootstrap --variant=minbase --include=$INCLUDE $SUITE from $MIRROR"
start=$(date +%s)
debootstrap --variant=minbase --include="$INCLUDE" "$SUITE" "$ROOTFS" "$MIRROR" \
    >"$ROOTFS.log" 2>&1 || { tail -n 30 "$ROOTFS.log" >&2; rm -f "$ROOTFS.log"; exit 1; }
rm -f "$ROOTFS.log"
log "debootstrap took $(($(date +%s) - start)) s"

# Trim what a runtime image never needs.
rm -rf "$ROOTFS"/var/cache/apt/archives/*.deb "$ROOTFS"/var/lib/apt/lists/* \
    "$ROOTFS"/usr/share/doc/* "$ROOTFS"/usr/share/man/* "$ROOTFS"/usr/share/locale/* \
    "$ROOTFS"/var/log/*.log "$ROOTFS"/tmp/*

tar --numeric-owner -C "$ROOTFS" -c . \
    | docker import \
        --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
        --change 'CMD ["/bin/bash"]' \
        --message "debootstrap --variant=minbase $SUITE ($MIRROR)" \
        - "$IMAGE" >/dev/null
log "imported $IMAGE ($(docker image inspect --format '{{.Size}}' "$IMAGE") bytes) in $(($(date +%s) - start)) s total"
