# This stack's settings for viz: only what it changes from the node's own defaults (declared in
# its code, its one home). Every parameter with its default and meaning: docs/configuration.md,
# section viz and foxglove. For example:
#   ros__parameters: {write_search_png: false}
/**:
  ros__parameters: {}
