# One node of config/stack/emulated.yaml, for its own container (docker/compose.yaml).
name: panda_bridge
ready_timeout: 120
nodes:
- name: panda_bridge
  package: panda_bridge
  executable: bridge
  params: config/params/panda_bridge.yaml
  ready:
    services:
    - /panda_bridge/reset_scene
    actions:
    - /panda_bridge/execute_skill
    topics:
    - /panda_bridge/true_state
    - /joint_states
