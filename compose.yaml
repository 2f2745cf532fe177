# The pair as containers, each its own host on the deployment's network: a one-shot key
# maker, a Zenoh router, the two agents and the coordinator, all clients of the router
# over mutual TLS. The router admits only certificates of the deployment's CA and lets
# each identity put only what its role may (the coordinator commands, each agent its
# own state); every message is also signed with the pair's secret.
#
#   make compose-demo     # builds the image, runs the online scheme once, tears down
#
# or by hand (Docker or podman): `make wheelhouse`, then
#   docker compose run --rm keys && docker compose up router arm base coordinator
#
# The autonomous pair (thesis 7.2: no central unit): the profile `autonomous` runs the two
# agents alone, each pairing with the other through the router, each recording itself in
# $RUNS/autonomous/ROLE; no coordinator service takes part —
#   podman-compose --profile autonomous up -d --no-deps router arm-autonomous base-autonomous
#   rendezvous collect build/compose/runs/autonomous/arm build/compose/runs/autonomous/base
#
# Each running service mounts only its own material from $KEYS (default
# ./build/compose/keys, written by the keys service): the CA's certificate, its own
# certificate and key and, for the pair's processes, the pair secret. ca.key stays with
# the one-shot keys service.
name: rendezvous

x-project: &project
  build:
    context: .
    args:
      BASE: ${BASE:-python:3.11-slim}
  image: localhost/rendezvous:latest
  environment:
    MPLBACKEND: Agg

services:
  keys:
    <<: *project
    command: [rendezvous, keys, /keys, --pair, pair0, --host, router, --host, localhost]
    volumes:
      - ${KEYS:-./build/compose/keys}:/keys

  router:
    <<: *project
    command: [rendezvous, router, --keys, /keys, --pair, pair0, --listen, tls/0.0.0.0:7447]
    volumes:
      - ${KEYS:-./build/compose/keys}/ca.pem:/keys/ca.pem:ro
      - ${KEYS:-./build/compose/keys}/router.pem:/keys/router.pem:ro
      - ${KEYS:-./build/compose/keys}/router.key:/keys/router.key:ro

  arm:
    <<: *project
    depends_on: [router]
    command: [rendezvous, agent, arm, --pair, pair0, --keys, /keys, --connect, tls/router:7447,
              --config, /etc/rendezvous/scenario.toml, --connect-timeout, "120"]
    volumes:
      - ${KEYS:-./build/compose/keys}/ca.pem:/keys/ca.pem:ro
      - ${KEYS:-./build/compose/keys}/pair0/arm.pem:/keys/pair0/arm.pem:ro
      - ${KEYS:-./build/compose/keys}/pair0/arm.key:/keys/pair0/arm.key:ro
      - ${KEYS:-./build/compose/keys}/pair0/pair.key:/keys/pair0/pair.key:ro
      - ./deploy/scenario.toml:/etc/rendezvous/scenario.toml:ro

  base:
    <<: *project
    depends_on: [router]
    command: [rendezvous, agent, base, --pair, pair0, --keys, /keys, --connect, tls/router:7447,
              --config, /etc/rendezvous/scenario.toml, --connect-timeout, "120"]
    volumes:
      - ${KEYS:-./build/compose/keys}/ca.pem:/keys/ca.pem:ro
      - ${KEYS:-./build/compose/keys}/pair0/base.pem:/keys/pair0/base.pem:ro
      - ${KEYS:-./build/compose/keys}/pair0/base.key:/keys/pair0/base.key:ro
      - ${KEYS:-./build/compose/keys}/pair0/pair.key:/keys/pair0/pair.key:ro
      - ./deploy/scenario.toml:/etc/rendezvous/scenario.toml:ro

  coordinator:
    <<: *project
    depends_on: [router, arm, base]
    command: [rendezvous, run, online, --variant, improved, --no-spawn, --pair, pair0,
              --keys, /keys, --connect, tls/router:7447, --config,
              /etc/rendezvous/scenario.toml, --wait, "120", --out, /runs/compose, --force,
              --no-plots, --json]
    volumes:
      - ${KEYS:-./build/compose/keys}/ca.pem:/keys/ca.pem:ro
      - ${KEYS:-./build/compose/keys}/pair0/coordinator.pem:/keys/pair0/coordinator.pem:ro
      - ${KEYS:-./build/compose/keys}/pair0/coordinator.key:/keys/pair0/coordinator.key:ro
      - ${KEYS:-./build/compose/keys}/pair0/pair.key:/keys/pair0/pair.key:ro
      - ./deploy/scenario.toml:/etc/rendezvous/scenario.toml:ro
      - ${RUNS:-./build/compose/runs}:/runs

  arm-autonomous:
    <<: *project
    profiles: [autonomous]
    depends_on: [router]
    command: [rendezvous, agent, arm, --autonomous, --once, --record, /runs/autonomous/arm,
              --pair, pair0, --keys, /keys, --connect, tls/router:7447, --config,
              /etc/rendezvous/scenario.toml, --set, 'network.mode="decentralized"',
              --variant, improved, --connect-timeout, "120"]
    volumes:
      - ${KEYS:-./build/compose/keys}/ca.pem:/keys/ca.pem:ro
      - ${KEYS:-./build/compose/keys}/pair0/arm.pem:/keys/pair0/arm.pem:ro
      - ${KEYS:-./build/compose/keys}/pair0/arm.key:/keys/pair0/arm.key:ro
      - ${KEYS:-./build/compose/keys}/pair0/pair.key:/keys/pair0/pair.key:ro
      - ./deploy/scenario.toml:/etc/rendezvous/scenario.toml:ro
      - ${RUNS:-./build/compose/runs}:/runs

  base-autonomous:
    <<: *project
    profiles: [autonomous]
    depends_on: [router]
    command: [rendezvous, agent, base, --autonomous, --once, --record, /runs/autonomous/base,
              --pair, pair0, --keys, /keys, --connect, tls/router:7447, --config,
              /etc/rendezvous/scenario.toml, --set, 'network.mode="decentralized"',
              --variant, improved, --connect-timeout, "120"]
    volumes:
      - ${KEYS:-./build/compose/keys}/ca.pem:/keys/ca.pem:ro
      - ${KEYS:-./build/compose/keys}/pair0/base.pem:/keys/pair0/base.pem:ro
      - ${KEYS:-./build/compose/keys}/pair0/base.key:/keys/pair0/base.key:ro
      - ${KEYS:-./build/compose/keys}/pair0/pair.key:/keys/pair0/pair.key:ro
      - ./deploy/scenario.toml:/etc/rendezvous/scenario.toml:ro
      - ${RUNS:-./build/compose/runs}:/runs
