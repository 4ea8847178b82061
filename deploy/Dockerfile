# Runtime images of precog: the release binaries built on the host, on a Debian bookworm base.
#
# The build context is a staging folder holding `bin/coordinator`, `bin/worker` and
# `coordinator-start.sh` (what `deploy/build-images.sh` prepares from `target/release/`), so no
# registry and no compiler are needed inside the build. Targets:
#   coordinator  ENTRYPOINT coordinator   (tagged precog-coordinator)
#   worker       ENTRYPOINT worker        (tagged precog-worker)
# BASE_IMAGE defaults to the local debootstrap image from `deploy/build-base.sh`; with internet
# access use `--build-arg BASE_IMAGE=debian:bookworm-slim` (tini is then installed with apt).
# The host must build the binaries against the same glibc (Debian bookworm, 2.36) or older.
ARG BASE_IMAGE=precog-base:bookworm

FROM ${BASE_IMAGE} AS runtime
RUN set -eu; \
    if ! command -v tini >/dev/null 2>&1; then \
        apt-get update; \
        DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends tini; \
        rm -rf /var/lib/apt/lists/*; \
    fi; \
    groupadd --system --gid 10001 precog; \
    useradd --system --uid 10001 --gid precog --home-dir /data --shell /usr/sbin/nologin precog; \
    mkdir -p /data; \
    chown precog:precog /data
COPY bin/coordinator bin/worker /usr/local/bin/
COPY coordinator-start.sh /usr/local/bin/precog-coordinator-start
# Fail the build, not the cluster, when a shared library the binaries need is missing.
RUN coordinator --help >/dev/null && worker --help >/dev/null
USER precog
WORKDIR /data
VOLUME ["/data"]
ENV RUST_LOG=info
LABEL org.opencontainers.image.title="precog"

FROM runtime AS worker
ENTRYPOINT ["/usr/bin/tini", "--", "/usr/local/bin/worker"]

FROM runtime AS coordinator
EXPOSE 50051
ENTRYPOINT ["/usr/bin/tini", "--", "/usr/local/bin/coordinator"]
