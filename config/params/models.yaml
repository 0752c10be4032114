# The model services; each node's name is its model (analytical_pick_place, analytical_drawer,
# simulator). Every model option is a parameter of its node, defaulting to the package's
# src/mde_models/mde_models/models/models.yaml: set this stack's own here, per node, e.g.
#   /models/simulator:
#     ros__parameters: {workers: 1, timestep: 0.005}
/**:
  ros__parameters: {}
