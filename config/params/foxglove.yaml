# This stack's settings for foxglove: only what it changes from the node's own defaults (declared in
# its code, its one home). Every parameter with its default and meaning: docs/configuration.md,
# section viz and foxglove. For example:
#   ros__parameters: {host: 0.0.0.0}   (every interface: mind who can reach it)
/**:
  ros__parameters: {}
