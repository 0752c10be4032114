# The simulated lab's settings (config/stack/lab.yaml): only what it changes from the lab node's
# own defaults (src/panda_lab/panda_lab/lab_node.py). Every parameter with its default and meaning:
# docs/configuration.md, section lab.
/**:
  ros__parameters: {}
