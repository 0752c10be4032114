# The model services; each node's name is its model (analytical_pick_place, analytical_drawer,
# simulator). Model options live in src/mde_models/mde_models/models/models.yaml.
/**:
  ros__parameters: {}
