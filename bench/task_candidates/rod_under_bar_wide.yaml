# rod_under_bar (bench/task_candidates/rod_under_bar.yaml) with a box wide enough both ways for
# the 0.26 rod to lie flat. On seeds 70100-70123 (rod_under_bar_long, bench/results/
# task_candidates_70100.md) the rods that failed were all rod_1 (0.26 long), at rest with their axis
# across the box (along y), the lower end on the floor and the upper end on the -y wall's rim,
# 0.003-0.019 above it: rod_under_bar's box is 0.216 wide inside, narrower than the rod, so a rod
# that falls across it cannot lie down whatever the box's length or depth below ~0.19.
# Here 0.36 x 0.34 outside (0.336 x 0.316 inside), still longest along x so that drop_calls keeps
# the hand's heading of rod_under_bar (a square box made it turn the hand 90 deg on the way, and a
# pilot on seed 70105 lost the rod in transit outside the box); its centre moved 0.02 further from
# the rods so that its +y wall (y = -0.12) stays clear of a hand picking a rod at y = 0.02 (hand_footprint:
# 0.104 each side across the rod). Same depth (0.18), bar and start ranges as rod_under_bar.
# Only piloted (single episodes), not measured with the bench: seeds 70103 and 70105 (rod_1) with
# this box both lost the rod in transit, which came to rest across the +y wall's rim, 0.05-0.06 above it.
# A design candidate (bench/bench_task_candidates.py), not a task of the stack.
include: rod_under_bar.yaml
name: rod_under_bar_wide
description: Place one of two steel rods, their centres under a bar, into a wide, deep box.
box:
  center: [0.50, -0.29]
  size: [0.36, 0.34, 0.18]       # outer extents; rod_under_bar's box is 0.32 x 0.24
