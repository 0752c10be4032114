# Perception on a real cell (and the simulated labs): only what differs from the node's own defaults
# (docs/configuration.md, section perception). The node's topic defaults are realsense2_camera's:
# /camera/<camera>/color/image_raw, /camera/<camera>/aligned_depth_to_color/image_raw (16UC1,
# millimetres, 0 invalid) and /camera/<camera>/color/camera_info, for drivers started with
# camera_name overhead_camera and hand_camera. Drivers named otherwise: set overhead_camera_name /
# hand_camera_name (and camera_namespace if the drivers' differs). The cameras' poses come from
# /tf_static (the calibration_publisher node).
/**:
  ros__parameters:
    camera_poses: tf
