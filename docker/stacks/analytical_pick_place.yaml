# One node of config/stack/emulated.yaml, for its own container (docker/compose.yaml).
name: analytical_pick_place
ready_timeout: 120
nodes:
- name: analytical_pick_place
  package: mde_models
  executable: model_service
  namespace: models
  params: config/params/models.yaml
  respawn: true
  ready:
    services:
    - /models/analytical_pick_place/predict
