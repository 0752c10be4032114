# The default stack: the MuJoCo-emulated Panda, the three model services, perception, the MDE
# service (the shipped artifacts unless config/params/mde.yaml names others) and the planner.
# Each node runs in its own process. `ready` lists what must be discoverable before the node
# counts as up. `respawn: true` restarts a node that dies (the launcher stops the stack otherwise).
# `per_arm: true`: part of one arm; `./mde up --arms N` starts it once per arm under /arm_K (its
# names move there), the other nodes once for all arms.
name: emulated
ready_timeout: 120
nodes:
  - name: panda_bridge
    per_arm: true            # one per arm under ./mde up --arms N (/arm_0/...)
    package: panda_bridge
    executable: bridge
    params: config/params/panda_bridge.yaml
    respawn: true            # a new bridge starts with seed 0's scene: reset it before the next goal
    ready:
      services: [/panda_bridge/reset_scene]
      actions: [/panda_bridge/execute_skill]
      topics: [/panda_bridge/true_state, /joint_states]
  - name: analytical_pick_place
    package: mde_models
    executable: model_service
    namespace: models
    params: config/params/models.yaml
    respawn: true
    ready: {services: [/models/analytical_pick_place/predict]}
  - name: analytical_drawer
    package: mde_models
    executable: model_service
    namespace: models
    params: config/params/models.yaml
    respawn: true
    ready: {services: [/models/analytical_drawer/predict]}
  - name: simulator
    package: mde_models
    executable: model_service
    namespace: models
    params: config/params/models.yaml
    respawn: true
    ready: {services: [/models/simulator/predict]}
  - name: perception
    per_arm: true
    package: mde_perception
    executable: perception
    params: config/params/perception.yaml
    respawn: true
    ready: {topics: [/perception/world_state]}
  - name: mde
    package: mde_estimators
    executable: mde_service
    params: config/params/mde.yaml
    respawn: true
    ready: {services: [/mde/estimate_deviation]}
  - name: mde_planner
    per_arm: true
    package: mde_planner
    executable: planner
    params: config/params/planner.yaml
    respawn: true
    ready: {actions: [/mde_planner/plan_task]}
  # what a person sees: markers and frames, and the Foxglove WebSocket server
  # (`./mde up --without foxglove,viz` leaves them out)
  - name: viz
    per_arm: true
    package: mde_viz
    executable: viz
    params: config/params/viz.yaml
    respawn: true
    ready: {topics: [/mde/scene]}
  - name: foxglove
    package: mde_viz
    executable: foxglove
    params: config/params/foxglove.yaml
    respawn: true
