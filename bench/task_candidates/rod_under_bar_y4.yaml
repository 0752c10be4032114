# rod_under_bar_y3 (bench/task_candidates/rod_under_bar_y3.yaml) with the rods kept far enough apart
# that the hand at one rod's end stays clear of the other.
# Why (seeds 70300-70323, measured once as y3's report, bench/results/task_candidates_70300.md):
# the ceiling reached 22/24; both misses were the designed end grasp of rod_1 closing on nothing,
# its open fingers landing on rod_0, whose centre lay 0.062 and 0.066 away across the rods (the
# common min_rod_gap, 0.05, lets the two rods lie that close side by side). A hand grasping a rod
# reaches 0.104 to each side of it (start.hand_footprint, across) and the other rod is 0.01 wide
# to its axis: 0.12 between the rods' axes keeps every end grasp clear. Derived from the hand's
# geometry, not from the seeds; 70300-70323 are iteration seeds from here on, the report is on
# seeds not used before.
# A design candidate (bench/bench_task_candidates.py), not a task of the stack.
include: rod_under_bar_y3.yaml
name: rod_under_bar_y4
description: Place one of two steel rods, their centres under a bar, into a long, deep box beyond their ends.
start:
  min_rod_gap: 0.12            # closest approach of the two rods' axes (common.yaml: 0.05)
