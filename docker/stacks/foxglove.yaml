# One node of config/stack/emulated.yaml, for its own container (docker/compose.yaml). Inside its
# container it listens on every interface; compose publishes the port on the host's loopback only.
name: foxglove
ready_timeout: 120
nodes:
- name: foxglove
  package: mde_planner
  executable: foxglove
  params: config/params/foxglove.yaml
  parameters: {host: 0.0.0.0}
  respawn: true
