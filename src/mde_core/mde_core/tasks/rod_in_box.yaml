# RodInBox: put the target rod into an open box.
include: common.yaml  # workspace, transit height, table, rods and the shared settings
name: rod_in_box
description: Place one of two steel rods into an open box.
box:
  center: [0.50, -0.27]        # xy of the box centre; it stands on the table
  size: [0.32, 0.24, 0.10]     # outer extents
  wall: 0.012
start:                # start-state distribution of reset_scene (with common.yaml's)
  rod_x: [0.40, 0.60]
  rod_y: [0.02, 0.20]
generators:
  drop:
    offsets: [[0.0, 0.0], [-0.05, 0.0], [-0.03, 0.0], [0.03, 0.0], [0.0, 0.025], [0.0, -0.025]]   # rod centre from the box centre (m)
models: [simulator, analytical_pick_place]   # slowest to fastest: the planner's order (anchor first)
skills: [pick, lift_and_drop]
planner:             # the multi-queue planner's settings for this task (src/mde_planner; with common.yaml's)
  weights: [10.0, 1.0]         # one per model above, decreasing: how much slower models are penalised (paper)
  eps: 5.0                     # heuristic inflation (paper: 5 in RodInBox)
