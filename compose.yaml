# The pair as containers: a Zenoh router, the two agents and the coordinator, each its
# own service, all talking through the router in client mode. The scenario is mounted
# as a file. (No Docker engine runs on the project's machines: tests/test_deploy.py
# checks this file and runs the same topology as local processes.)
#
#   docker compose up --build        # runs the online scheme once; outputs in ./runs/compose
name: rendezvous

x-project: &project
  build: .
  image: rendezvous:latest
  environment:
    MPLBACKEND: Agg
  depends_on:
    - router

services:
  router:
    image: eclipse/zenoh:1.1.0
    command: ["--listen", "tcp/0.0.0.0:7447", "--no-multicast-scouting"]
    ports:
      - "7447:7447"

  arm:
    <<: *project
    command:
      - rendezvous
      - agent
      - arm
      - --pair
      - pair0
      - --zenoh-config
      - /etc/rendezvous/zenoh-client.json5
      - --config
      - /etc/rendezvous/scenario.toml
    volumes:
      - ./deploy/zenoh-client.json5:/etc/rendezvous/zenoh-client.json5:ro
      - ./deploy/scenario.toml:/etc/rendezvous/scenario.toml:ro

  base:
    <<: *project
    command:
      - rendezvous
      - agent
      - base
      - --pair
      - pair0
      - --zenoh-config
      - /etc/rendezvous/zenoh-client.json5
      - --config
      - /etc/rendezvous/scenario.toml
    volumes:
      - ./deploy/zenoh-client.json5:/etc/rendezvous/zenoh-client.json5:ro
      - ./deploy/scenario.toml:/etc/rendezvous/scenario.toml:ro

  coordinator:
    <<: *project
    depends_on:
      - router
      - arm
      - base
    command:
      - rendezvous
      - run
      - online
      - --variant
      - improved
      - --no-spawn
      - --pair
      - pair0
      - --zenoh-config
      - /etc/rendezvous/zenoh-client.json5
      - --config
      - /etc/rendezvous/scenario.toml
      - --wait
      - "120"
      - --out
      - /runs/compose
    volumes:
      - ./deploy/zenoh-client.json5:/etc/rendezvous/zenoh-client.json5:ro
      - ./deploy/scenario.toml:/etc/rendezvous/scenario.toml:ro
      - ./runs:/runs
