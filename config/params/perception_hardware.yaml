# Perception on a real cell (and the simulated lab): only what differs from the node's own defaults
# (docs/configuration.md, section perception). The cameras publish as realsense2_camera does, under
# each camera's name; their poses come from /tf_static (the calibration_publisher node).
/**:
  ros__parameters:
    image_topic: color/image_raw
    depth_topic: aligned_depth_to_color/image_raw   # 16UC1, millimetres, 0 invalid
    info_topic: color/camera_info
    camera_poses: tf
