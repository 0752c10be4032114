# Candidate (c) of issue 40: a narrow, tall bin, so that where a dropped rod comes to rest depends
# on its contact with the bin's walls. Rods start as in rod_in_box.
# A design candidate (bench/bench_task_candidates.py), not a task of the stack.
include: ../../src/mde_core/mde_core/tasks/rod_in_box.yaml   # rod_in_box with the changes below
name: narrow_bin
description: Place one of two steel rods into a narrow, tall bin.
box:
  center: [0.50, -0.25]
  size: [0.324, 0.114, 0.20]     # inside 0.30 x 0.09: the closed fingers (0.035 each side of the rod) just fit
generators:
  drop:
    offsets: [[0.0, 0.0], [-0.05, 0.0], [-0.03, 0.0], [0.03, 0.0], [0.0, 0.005], [0.0, -0.005]]   # rod centre from the bin centre (m)
