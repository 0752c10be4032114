# This stack's settings for panda_bridge: only what it changes from the node's own defaults (declared in
# its code, its one home). Every parameter with its default and meaning: docs/configuration.md,
# section panda_bridge. For example:
#   ros__parameters: {real_time_factor: 1.0, disturbance: first_drop_slips}
/**:
  ros__parameters: {}
