# Candidate (a) of issue 40: both rods lie along x with their centres under a bar that the hand
# cannot pass, so only grasps near an end reach them, and a heavy rod grasped there pivots in the
# fingers (the emulated arm reproduces it; Analytical (Pick & Place) assumes a rigid grasp). The
# box is deeper than rod_in_box's so that a pivoted rod, which lands leaning, can lie below its rim.
# A design candidate (bench/bench_task_candidates.py), not a task of the stack.
include: ../../src/mde_core/mde_core/tasks/rod_in_box.yaml   # rod_in_box with the changes below
name: rod_under_bar
description: Place one of two steel rods, their centres under a bar, into a deep box.
box:
  size: [0.32, 0.24, 0.18]       # outer extents; rod_in_box's box is 0.10 deep
obstacles:                       # static boxes (scene_mjcf._obstacles): the emulator and the simulator see them
  # along y over x = 0.50, from y = -0.06 to 0.30: above every start rod's centre, clear of the box;
  # its underside 0.13 above the table: the hand cannot pass it, a rod hanging from an end grasp can
  - {name: bar, center: [0.50, 0.12, 0.14], size: [0.06, 0.36, 0.02]}
start:
  rod_x: [0.49, 0.51]            # centres under the bar (half width 0.03)
  rod_y: [0.02, 0.20]
  rod_yaw: [-0.15, 0.15]         # along x, across the bar: the centre and half-way grasps are under it
