# A precog cluster on one Docker host: one coordinator (remote workers only) and N workers.
#
#   deploy/build-images.sh                                   # images, from local parts only
#   export PRECOG_TOKEN=$(head -c 16 /dev/urandom | od -An -tx1 | tr -d ' \n')
#   PRECOG_UID=$(id -u) PRECOG_GID=$(id -g) \
#     docker-compose -f deploy/docker-compose.yml up -d --scale worker=4
#   docker-compose -f deploy/docker-compose.yml logs -f coordinator
#   docker-compose -f deploy/docker-compose.yml down
#
# The run is described by a TOML file (every coordinator flag is a key), bind-mounted read-only;
# results and checkpoints go to PRECOG_RESULTS on the host (default deploy/results/), in run/.
# The coordinator resumes from its checkpoint when it is restarted on an existing run folder.
# Works with docker-compose v1 (1.27+) and the `docker compose` plugin.

x-precog-common: &precog-common
  user: "${PRECOG_UID:-10001}:${PRECOG_GID:-10001}"
  environment:
    PRECOG_TOKEN: "${PRECOG_TOKEN:?set PRECOG_TOKEN to the cluster's shared token}"
    RUST_LOG: "${RUST_LOG:-info}"
  networks: [precog]
  logging:
    driver: json-file
    options: { max-size: "10m", max-file: "3" }

services:
  coordinator:
    <<: *precog-common
    image: "precog-coordinator:${PRECOG_TAG:-latest}"
    hostname: coordinator
    entrypoint: ["/usr/bin/tini", "--", "/usr/local/bin/precog-coordinator-start"]
    command:
      - "--config"
      - "/etc/precog/run.toml"
      - "--listen"
      - "0.0.0.0:50051"
      - "--local-workers"
      - "0"
    volumes:
      - "${PRECOG_CONFIG:-./run.toml}:/etc/precog/run.toml:ro"
      - "${PRECOG_RESULTS:-./results}:/data"
    ports:
      - "${PRECOG_PUBLISH:-127.0.0.1:50051}:50051"
    restart: on-failure

  worker:
    <<: *precog-common
    image: "precog-worker:${PRECOG_TAG:-latest}"
    command:
      - "--connect"
      - "coordinator:50051"
      - "--threads"
      - "${PRECOG_WORKER_THREADS:-1}"
    depends_on: [coordinator]
    restart: on-failure
    stop_grace_period: 30s

networks:
  precog: {}
