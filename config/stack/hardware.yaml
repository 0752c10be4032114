# The real Panda through franka-interface (frankapy) instead of the emulation: the default stack
# (emulated.yaml: the three model services, perception, the MDE service, the planner, viz and
# Foxglove) with the bridge's franka backend. A real bridge has no reset_scene and no true state:
# it is ready once its action and joint states are up, and it is not respawned (a restart of the
# arm's bridge is an operator's decision). Add the recorder as emulated_record.yaml does
# (`./mde up --config config/stack/hardware_record.yaml`).
# Perception reads the cameras as realsense2_camera publishes them (`<camera>/color/image_raw`,
# `<camera>/aligned_depth_to_color/image_raw`, `<camera>/color/camera_info`; the drivers are the
# cell's, started beside this stack) and their poses from /tf_static, where calibration_publisher
# sends the cell's calibration file: set `calibration_file` to the cell's own.
name: hardware
include: emulated.yaml
nodes:
  - name: panda_bridge
    params: config/params/panda_bridge_hardware.yaml
    respawn: false
    ready:
      actions: [/panda_bridge/execute_skill]
      topics: [/joint_states]
  - name: perception
    params: config/params/perception_hardware.yaml
  - name: calibration_publisher
    package: mde_perception
    executable: calibration_publisher
    parameters: {calibration_file: config/calibration/cell.yaml}   # the cell's own: write it (docs/real-robot.md)
    respawn: true
    ready: {topics: [/tf_static]}
