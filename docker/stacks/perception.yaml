# One node of config/stack/emulated.yaml, for its own container (docker/compose.yaml).
name: perception
ready_timeout: 120
nodes:
- name: perception
  package: mde_perception
  executable: perception
  params: config/params/perception.yaml
  respawn: true
  ready:
    topics:
    - /perception/world_state
