# rod_under_bar (bench/task_candidates/rod_under_bar.yaml) turned a quarter turn: the rods lie
# along y, their centres under a bar along x, and the box, long along y, lies beyond their -y ends.
# Why: on seeds 70100-70123 (bench/results/task_candidates_70100.md, rod_under_bar_long) every
# failed first drop was rod_1 (0.26 long) at rest across the box (its axis along y) on a wall's rim:
# a rod pivoted in an end grasp pivots about the fingers' axis, across the rod, and the transit across
# the rod (along -y, as in rod_under_bar) turned it round on the way. Here the transit runs along
# the rods, in the plane the rod pivots in. Only piloted (single episodes on seeds 70101, 70102,
# 70103, 70105), not measured with the bench: every rod reached the box in the fingers, but rod_1 then
# slid towards its grasped (-y) end and came to rest on the far wall's rim, 0.04-0.05 above it with a
# 0.36 long box, 0.03 with this 0.46 long one; rod_under_bar_y2.yaml (this file with the box 0.56 long)
# is the measured candidate. Same bar section and height, same depth.
# A design candidate (bench/bench_task_candidates.py), not a task of the stack.
include: rod_under_bar.yaml
name: rod_under_bar_y
description: Place one of two steel rods, their centres under a bar, into a deep box beyond their ends.
box:
  center: [0.50, -0.31]          # its +y wall at y = -0.08, clear of a hand at a rod's -y end
  size: [0.32, 0.46, 0.18]       # outer extents; longest along y, the rods' heading
obstacles:
  # along x over y = 0.12, from x = 0.32 to 0.68: above every start rod's centre; underside 0.13
  - {name: bar, center: [0.50, 0.12, 0.14], size: [0.36, 0.06, 0.02]}
start:
  rod_x: [0.42, 0.58]            # the two rods side by side (start.min_rod_gap apart)
  rod_y: [0.11, 0.13]            # centres under the bar (half width 0.03)
  rod_yaw: [-1.7208, -1.4208]    # along y (-pi/2 +- 0.15), across the bar: the designed end grasp
                                 # (pick_calls index 1, at +axis) is then the -y end, nearest the box
