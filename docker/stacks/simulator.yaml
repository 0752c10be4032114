# One node of config/stack/emulated.yaml, for its own container (docker/compose.yaml).
name: simulator
ready_timeout: 120
nodes:
- name: simulator
  package: mde_models
  executable: model_service
  namespace: models
  params: config/params/models.yaml
  respawn: true
  ready:
    services:
    - /models/simulator/predict
