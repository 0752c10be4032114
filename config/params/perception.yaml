# This stack's settings for perception: only what it changes from the node's own defaults (declared in
# its code, its one home). Every parameter with its default and meaning: docs/configuration.md,
# section perception. For example:
#   ros__parameters: {colour_only_cameras: hand_camera}
/**:
  ros__parameters: {}
