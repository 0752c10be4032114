"""The simulated lab: the real cell's control PC, camera drivers and table, emulated, so that the
hardware stack runs unchanged on a machine without a Panda (lab_node.py)."""
