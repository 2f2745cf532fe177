# The pair as containers: a one-shot key maker, a Zenoh router, the two agents and the
# coordinator, each its own service, all clients of the router over mutual TLS. The
# router admits only certificates of the deployment's CA and lets each identity put only
# what its role may (the coordinator commands, each agent its own state); every message
# is also signed with the pair's secret. The scenario is mounted as a file. (No Docker
# engine runs on the project's machines: tests/test_deploy.py checks this file and
# tests/test_distributed.py runs the same topology as local processes.)
#
#   docker compose up --build        # runs the online scheme once; outputs in ./runs/compose
#
# Here every service mounts the whole keys volume; on real machines give each one only
# its own identity (DIR/ca.pem, DIR/pair0/ROLE.*, DIR/pair0/pair.key) and keep ca.key
# offline.
name: rendezvous

x-project: &project
  build: .
  image: rendezvous:latest
  environment:
    MPLBACKEND: Agg

services:
  keys:
    <<: *project
    command: [rendezvous, keys, /keys, --pair, pair0, --host, router, --host, localhost]
    volumes:
      - keys:/keys

  router:
    <<: *project
    command: [rendezvous, router, --keys, /keys, --listen, tls/0.0.0.0:7447]
    depends_on:
      keys:
        condition: service_completed_successfully
    ports:
      - "7447:7447"
    volumes:
      - keys:/keys:ro

  arm:
    <<: *project
    depends_on: [router]
    command:
      - rendezvous
      - agent
      - arm
      - --pair
      - pair0
      - --keys
      - /keys
      - --connect
      - tls/router:7447
      - --config
      - /etc/rendezvous/scenario.toml
    volumes:
      - keys:/keys:ro
      - ./deploy/scenario.toml:/etc/rendezvous/scenario.toml:ro

  base:
    <<: *project
    depends_on: [router]
    command:
      - rendezvous
      - agent
      - base
      - --pair
      - pair0
      - --keys
      - /keys
      - --connect
      - tls/router:7447
      - --config
      - /etc/rendezvous/scenario.toml
    volumes:
      - keys:/keys:ro
      - ./deploy/scenario.toml:/etc/rendezvous/scenario.toml:ro

  coordinator:
    <<: *project
    depends_on: [router, arm, base]
    command:
      - rendezvous
      - run
      - online
      - --variant
      - improved
      - --no-spawn
      - --pair
      - pair0
      - --keys
      - /keys
      - --connect
      - tls/router:7447
      - --config
      - /etc/rendezvous/scenario.toml
      - --wait
      - "120"
      - --out
      - /runs/compose
    volumes:
      - keys:/keys:ro
      - ./deploy/scenario.toml:/etc/rendezvous/scenario.toml:ro
      - ./runs:/runs

volumes:
  keys:
