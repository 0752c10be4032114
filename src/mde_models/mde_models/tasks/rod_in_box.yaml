# RodInBox: put the target rod into an open box.
# Frame `world`: origin at the robot base on the table top, x away from the robot, z up.
name: rod_in_box
description: Place one of two steel rods into an open box.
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
box:
  center: [0.50, -0.27]        # xy of the box centre; it stands on the table
  size: [0.32, 0.24, 0.10]     # outer extents
  wall: 0.012
start:                # start-state distribution of reset_scene
  rod_x: [0.40, 0.60]
  rod_y: [0.02, 0.20]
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
    offsets: [[0.0, 0.0], [-0.05, 0.0], [-0.03, 0.0], [0.03, 0.0], [0.0, 0.025], [0.0, -0.025]]   # rod centre from the box centre (m), along the rod
                                 # (+ towards its raised end: a rod pivoted in an end grasp topples that way) and across it
    heights: [0.015, 0.04]       # the rod's lowest point this far above the rim (m)
    finger_reach: 0.035          # the closed fingers' outer faces from the rod's axis: they stay inside the box too
    edge_margin: 0.005           # the rod's and the fingers' footprint keep this far inside the box's walls
physics:             # the emulated world's physics set (scene_mjcf.py; see src/panda_bridge/README.md)
  timestep: 0.002
  integrator: implicitfast
  cone: elliptic
  impratio: 10
  noslip_iterations: 20        # without it soft contacts creep: a held rod's pitch grows with time
  rod_friction: [1.0, 0.005, 0.0001]   # slide, torsion, roll; condim 6 (pads use the same)
  pad_friction: [1.0, 0.005, 0.0001]   # finger pads: low torsion, so a rod held off centre pivots
  surface_friction: [0.5, 0.005, 0.0001]  # table, box, chest, drawer (wood); wins over the rod's
  grip_force: 20.0             # N per finger at the force limit: holds a centre grasp, lets an end grasp pivot
  wood_density: 600.0          # kg/m^3 of the drawer tray
cameras:
  overhead: {pos: [0.50, -0.12, 1.00], fovy: 45.0, aspect: 1.3333}   # straight down, image right = world -y; aspect of 640 x 480
models: [simulator, analytical_pick_place]   # slowest to fastest: the planner's order (anchor first)
skills: [pick, lift_and_drop]
planner:             # the multi-queue planner's settings for this task (src/mde_planner)
  weights: [10.0, 1.0]         # one per model above, decreasing: how much slower models are penalised (paper)
  eps: 5.0                     # heuristic inflation (paper: 5 in RodInBox)
  timeout_s: 300.0             # a goal's default time limit (PlanTask timeout_s 0)
  max_expansions: 10000
  duplicate_tolerance: 0.05    # states closer than this in every position (m) and axis are one node (paper)
  d_max: {pick: 0.03, lift_and_drop: 0.08, open_drawer: 0.06}   # precondition: d_hat < d_max (paper)
