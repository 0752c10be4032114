# rod_under_bar turned a quarter turn (bench/task_candidates/rod_under_bar_y.yaml: rods along y,
# centres under a bar along x, the designed end grasp at each rod's -y end, the box beyond those
# ends so that the transit runs along the rod, in the plane it pivots in), with the rods and bar
# 0.08 further +y and the box 0.56 long (0.536 inside), its +y wall at y = 0.00.
# Why (pilots on seeds 70101, 70102, 70103, 70105 of the iteration range 70100-70123): with the
# transit along the rods every rod_1 reached the box still in the fingers (a transit across the rod,
# as in rod_under_bar, swung it round and lost it on the way), but a released pivoted rod slides
# towards its grasped (-y) end and came to rest leaning on the far wall, 0.03-0.05 above the rim, with
# 0.336 and 0.436 of box inside; a 0.04 deeper box lifted the rod higher and lost it in transit.
# Here the far wall is 0.10 further again: in the pilot every rod lay flat on the floor.
# A design candidate (bench/bench_task_candidates.py), not a task of the stack.
include: rod_under_bar_y.yaml
name: rod_under_bar_y2
description: Place one of two steel rods, their centres under a bar, into a long, deep box beyond their ends.
box:
  center: [0.50, -0.28]          # its +y wall at y = 0.00, clear of a hand at a rod's -y end (y >= 0.06)
  size: [0.32, 0.56, 0.18]       # outer extents; 0.18 deep as rod_under_bar
obstacles:
  # along x over y = 0.20, from x = 0.32 to 0.68: above every start rod's centre; underside 0.13
  - {name: bar, center: [0.50, 0.20, 0.14], size: [0.36, 0.06, 0.02]}
start:
  rod_y: [0.19, 0.21]            # centres under the bar (half width 0.03); rod_x, rod_yaw as rod_under_bar_y
