# This stack's settings for the MDE service (/mde/estimate_deviation) and the transition recorder:
# only what it changes from the nodes' own defaults (declared in their code, their one home).
# Every parameter with its default and meaning: docs/configuration.md, section mde and
# transition_recorder. For example:
#   mde:
#     ros__parameters: {artifacts: runs/mde/mine}
mde:
  ros__parameters: {}
transition_recorder:
  ros__parameters: {}
