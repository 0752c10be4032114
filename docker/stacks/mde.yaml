# One node of config/stack/emulated.yaml, for its own container (docker/compose.yaml).
name: mde
ready_timeout: 120
nodes:
- name: mde
  package: mde_models
  executable: mde_service
  params: config/params/mde.yaml
  respawn: true
  ready:
    services:
    - /mde/estimate_deviation
