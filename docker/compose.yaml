# A coordinator and N workers in containers on one host (docs/farm-guide.md, "In containers").
#
#   docker compose -f docker/compose.yaml up -d --build            # coordinator + 2 workers
#   GPSFARM_WORKERS=4 docker compose -f docker/compose.yaml up -d  # or: up -d --scale worker=4
#   docker compose -f docker/compose.yaml run --rm cli submit /sweeps/quickstart.yaml \
#       --coordinator tcp://coordinator:5555
#   docker compose -f docker/compose.yaml run --rm cli status --coordinator tcp://coordinator:5555
#   docker compose -f docker/compose.yaml run --rm cli report --db /data/farm.db \
#       --sweep quickstart --out /data/quickstart-report
#   docker compose -f docker/compose.yaml cp coordinator:/data/quickstart-report .
#   docker compose -f docker/compose.yaml down      # the store stays in the volume `store`
#
# Paths are relative to this file: the build context is the repository root.

name: gpsfarm

# Every service uses the one image; each names the build too, so that none of them tries to pull
# gpsfarm:latest from a registry (BuildKit builds it once, the others hit the cache).
x-image: &image
  image: gpsfarm:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile
    args:
      # GPS_VERSION="$(git describe --always --dirty)" docker compose build
      GPS_VERSION: ${GPS_VERSION:-unknown}
  init: true  # a minimal init as PID 1 forwards signals and reaps children

services:
  coordinator:
    <<: *image
    # The store lives on the named volume: it survives `down` and image rebuilds, and a restarted
    # coordinator resumes from it alone.
    volumes:
      - store:/data
    # Bound to every interface of the container, but the container publishes no port (no `ports:`
    # section): only containers of this compose network can reach it. `--insecure` is required for
    # a non-loopback bind without keys and makes the coordinator warn at start. It is acceptable
    # here because the network is private to this compose project. In production, and whenever the
    # port is published or workers run on other machines, use CURVE keys instead:
    #   gpsfarm keys --out /data/keys --name coordinator            (once, on the volume)
    #   coordinator: --curve-secret /data/keys/coordinator.key --allow /data/allowed
    #   workers:     --curve-secret KEY --server-key coordinator.pub
    # (docs/farm-guide.md, "Security model").
    command: ["coordinator", "--db", "/data/farm.db", "--bind", "tcp://0.0.0.0:5555", "--insecure"]
    restart: unless-stopped
    # SIGTERM: the coordinator commits what it holds and exits; 30 s is ample.
    stop_grace_period: 30s

  worker:
    <<: *image
    depends_on:
      - coordinator
    # One job per core of the container by default (--slots 0 = hardware threads). Workers
    # reconnect with back-off, so the start order does not matter.
    command: ["worker", "--connect", "tcp://coordinator:5555"]
    deploy:
      replicas: ${GPSFARM_WORKERS:-2}
    restart: unless-stopped
    # `docker compose stop` sends one SIGTERM: the worker hands its running jobs back (they are
    # requeued at once) and exits within seconds. `docker compose kill -s USR1 worker` drains it
    # instead: it finishes its running jobs, takes no new ones, and exits.
    stop_grace_period: 30s

  # Command-line clients (submit, status, cancel, report) on the same network and volume:
  # `docker compose run --rm cli ...`. Not started by `up` (profile).
  cli:
    <<: *image
    profiles: ["tools"]
    volumes:
      - store:/data
      - ../sweeps:/sweeps:ro
    command: ["--help"]

volumes:
  store:
