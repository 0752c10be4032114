# rod_under_bar (bench/task_candidates/rod_under_bar.yaml) with a longer box: a rod pivoted in an
# end grasp (~43 deg) topples towards its raised end (+x of the box) when released; in
# rod_under_bar's box (inner length 0.296) the 0.26 rod came to rest leaning on the +x wall, its top
# up to 0.02 above the rim. Inner length 0.416 here: the rod, its lower end landing near the box
# centre's -x side (x ~ 0.40), can lie down (0.26 further along) before it meets the +x wall
# (x ~ 0.71). Same depth (0.18), bar and start ranges as rod_under_bar.
# A design candidate (bench/bench_task_candidates.py), not a task of the stack.
include: rod_under_bar.yaml
name: rod_under_bar_long
description: Place one of two steel rods, their centres under a bar, into a long, deep box.
box:
  size: [0.44, 0.24, 0.18]       # outer extents; rod_under_bar's box is 0.32 long
