# One node of config/stack/emulated.yaml, for its own container (docker/compose.yaml).
name: viz
ready_timeout: 120
nodes:
- name: viz
  package: mde_planner
  executable: viz
  params: config/params/viz.yaml
  respawn: true
  ready:
    topics:
    - /mde/scene
