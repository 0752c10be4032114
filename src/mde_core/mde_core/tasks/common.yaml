# What the two tasks share, written once: each task file names this file under `include:` and
# adds or overrides its own entries (mappings merge key by key, the task file winning; lists and
# values are replaced whole). The emulated world's physics and cameras are not here: they are in
# src/mde_core/mde_core/config/world.yaml.
# Frame `world`: origin at the robot base on the table top, x away from the robot, z up.
workspace:            # where the grasp frame may go (m)
  x: [0.25, 0.80]
  y: [-0.55, 0.55]
  z: [-0.005, 0.45]
transit_height: 0.18  # skills move between poses at this height (paper: 0.18)
table:
  size: [1.0, 1.2, 0.04]       # extents; its top is z = 0
  center: [0.50, 0.0]
rods:                 # steel square bars (density 7850 kg/m^3)
  - {name: rod_0, color: red,  size: [0.20, 0.020, 0.020], mass: 0.628}
  - {name: rod_1, color: blue, size: [0.26, 0.018, 0.018], mass: 0.661}
start:                # start-state distribution of reset_scene (the task files add the rods' ranges)
  rod_yaw: [-1.5708, 1.5708]
  hand_footprint: [0.064, 0.208]   # the Panda hand's collision extent along / across a grasped rod (arm model; a test checks it)
  view_margin: 0.03              # rods lie this far inside the overhead camera's view
  min_rod_gap: 0.05            # closest approach of the two rods' axes
  ee_position: [0.30, 0.0, 0.40]   # grasp frame at the start: above the table, out of the overhead view of the rods
  gripper_width: 0.08             # open
generators:          # the task-oriented skill parameters (skills.py); they set the planner's branching
  pick:
    count: 5                     # grasp points: the centre, each end (less end_inset), half way out each side
    end_inset: 0.01
  drop:                          # release poses that place the held rod (its offset in the hand included)
    count: 5                     # candidates: offsets x heights, heights-major, the first `count`
                                 # offsets (per task): rod centre from the container region's centre (m), along the rod
                                 # (+ towards its raised end: a rod pivoted in an end grasp topples that way) and across it
    heights: [0.015, 0.04]       # the rod's lowest point this far above the rim (m)
    finger_reach: 0.035          # the closed fingers' outer faces from the rod's axis: they stay inside the region too
    edge_margin: 0.005           # the rod's and the fingers' footprint keep this far inside the region
collect:             # ./mde collect --direct (mdecli/collect.py)
  steps_per_episode: 4         # skill calls an episode makes at most: a pick and a drop, twice
goal:                # the goal test (Task.goal_problem): the target rod lies in the container
  # true: its whole body inside the inner walls and below the rim, so a rod standing on an end in
  # the box (its top above the rim) is not in it, and the planner does not pick a standing rod
  # (skills.standing_problem): it asks for it to be laid down. false: inside the inner walls, its
  # top may reach above the rim (a rod standing in the box counts; one across the rim does not)
  below_rim: true
planner:             # the multi-queue planner's settings (src/mde_planner); the task files add weights, eps, ...
  timeout_s: 300.0             # a goal's default time limit (PlanTask timeout_s 0)
  max_expansions: 10000
  duplicate_tolerance: 0.05    # states closer than this in every position (m) and axis are one node (paper)
  d_max: {pick: 0.03, lift_and_drop: 0.08, open_drawer: 0.06}   # precondition: d_hat < d_max (paper)
