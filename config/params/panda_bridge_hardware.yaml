/**:
  ros__parameters:
    backend: franka_interface  # frankapy's FrankaArm talking to franka-interface on the control PC
    task: rod_in_box           # workspace limits and transit height come from the task file
    state_rate_hz: 20.0
    publish_cameras: false     # real cameras publish their own topics
