# The real arm's bridge: only what differs from panda_bridge's own defaults (docs/configuration.md,
# section panda_bridge).
/**:
  ros__parameters:
    backend: franka_interface  # frankapy's FrankaArm talking to franka-interface on the control PC
    publish_cameras: false     # real cameras publish their own topics
