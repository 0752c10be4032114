# This stack's settings for perception: only what it changes from the node's own defaults (declared in
# its code, its one home). Every parameter with its default and meaning: docs/configuration.md,
# section perception.
# The emulated cameras are mounted off their design poses (the world file's sensor model and
# cell_seed): perception is told the poses `./mde calibrate` estimated for that cell, never the
# emulator's true ones (the bridge's `<camera>/pose` topics). With `sensor_model: none` the cameras
# sit at their design poses: calibration_file config/calibration/nominal.yaml.
# The emulated bridge publishes each camera under its own name (`/<camera>/image_raw`,
# `/<camera>/depth/image_raw` 32FC1 metres, `/<camera>/camera_info`), not under a driver's namespace.
/**:
  ros__parameters:
    camera_poses: calibration   # calibration_file's default: config/calibration/emulated.yaml
    camera_namespace: ''
    image_topic: image_raw
    depth_topic: depth/image_raw
    info_topic: camera_info
