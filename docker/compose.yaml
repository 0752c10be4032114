# One container per node on one network. Each container runs `./mde up --only <node>`: that node of
# the default stack (config/stack/emulated.yaml, its one home), so readiness, output prefixes and
# clean stop work as on the host.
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
    command: [up, --only, panda_bridge]
  analytical_pick_place:
    <<: *node
    command: [up, --only, analytical_pick_place]
  analytical_drawer:
    <<: *node
    command: [up, --only, analytical_drawer]
  simulator:
    <<: *node
    command: [up, --only, simulator]
  perception:
    <<: *node
    command: [up, --only, perception]
  mde:
    <<: *node
    command: [up, --only, mde]
  mde_planner:
    <<: *node
    command: [up, --only, mde_planner]
    volumes: [search-records:/mde/runs]
  viz:
    <<: *node
    command: [up, --only, viz]
    volumes: [search-records:/mde/runs]   # the records come over ROS; their PNGs are kept beside them
  foxglove:
    <<: *node
    command: [up, --only, foxglove]
    ports: ["127.0.0.1:8765:8765"]

networks:
  mde: {}

volumes:
  search-records: {}
