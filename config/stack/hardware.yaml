# The real Panda through franka-interface (frankapy) instead of the emulation: the default stack
# (emulated.yaml: the three model services, perception, the MDE service, the planner, viz and
# Foxglove) with the bridge's franka backend. A real bridge has no reset_scene and no true state:
# it is ready once its action and joint states are up, and it is not respawned (a restart of the
# arm's bridge is an operator's decision). Add the recorder as emulated_record.yaml does
# (`./mde up --config config/stack/hardware_record.yaml`).
name: hardware
include: emulated.yaml
nodes:
  - name: panda_bridge
    params: config/params/panda_bridge_hardware.yaml
    respawn: false
    ready:
      actions: [/panda_bridge/execute_skill]
      topics: [/joint_states]
