# One model service: a small real node for checks of how the graph is reachable.
name: one_model
nodes:
  - name: analytical_pick_place
    package: mde_models
    executable: model_service
    namespace: models
    ready: {services: [/models/analytical_pick_place/predict]}
