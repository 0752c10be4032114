# One container per node on one network. Each container runs `./mde up` with a one-node stack
# file from docker/stacks/, so readiness, output prefixes and clean stop work as on the host.
x-node: &node
  build: {context: .., dockerfile: docker/Dockerfile}
  image: mde-planner:latest
  environment:
    ROS_DOMAIN_ID: "${ROS_DOMAIN_ID:-0}"
    ROS_AUTOMATIC_DISCOVERY_RANGE: SUBNET
  networks: [mde]
  stop_signal: SIGINT
  stop_grace_period: 10s

services:
  panda_bridge:
    <<: *node
    command: [up, --config, docker/stacks/panda_bridge.yaml]
  analytical_pick_place:
    <<: *node
    command: [up, --config, docker/stacks/analytical_pick_place.yaml]
  analytical_drawer:
    <<: *node
    command: [up, --config, docker/stacks/analytical_drawer.yaml]
  simulator:
    <<: *node
    command: [up, --config, docker/stacks/simulator.yaml]
  perception:
    <<: *node
    command: [up, --config, docker/stacks/perception.yaml]
  mde:
    <<: *node
    command: [up, --config, docker/stacks/mde.yaml]
  mde_planner:
    <<: *node
    command: [up, --config, docker/stacks/mde_planner.yaml]
    volumes: [search-records:/mde/runs]
  viz:
    <<: *node
    command: [up, --config, docker/stacks/viz.yaml]
    volumes: [search-records:/mde/runs]   # reads the planner's records, writes their PNGs beside them
  foxglove:
    <<: *node
    command: [up, --config, docker/stacks/foxglove.yaml]
    ports: ["127.0.0.1:8765:8765"]

networks:
  mde: {}

volumes:
  search-records: {}
