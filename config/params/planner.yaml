# This stack's settings for mde_planner: only what it changes from the node's own defaults (declared in
# its code, its one home). Every parameter with its default and meaning: docs/configuration.md,
# section mde_planner. For example:
#   ros__parameters: {state_timeout_s: 5.0, record_dir: /data/search}
/**:
  ros__parameters: {}
