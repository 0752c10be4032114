# The real Panda through franka-interface (frankapy) instead of the emulation, with the three model services and perception.
# Each node runs in its own process. `ready` lists what must be discoverable before the node
# counts as up. `respawn: true` restarts a node that dies (the launcher stops the stack otherwise).
name: hardware
ready_timeout: 120
nodes:
  - name: panda_bridge
    package: panda_bridge
    executable: bridge
    params: config/params/panda_bridge_hardware.yaml
    ready:
      actions: [/panda_bridge/execute_skill]
      topics: [/joint_states]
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
    package: mde_perception
    executable: perception
    params: config/params/perception.yaml
    respawn: true
    ready: {topics: [/perception/world_state]}
  # what a person sees: markers and frames, and the Foxglove WebSocket server
  # (`./mde up --config config/stack/hardware.yaml --without foxglove,viz` leaves them out)
  - name: viz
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
