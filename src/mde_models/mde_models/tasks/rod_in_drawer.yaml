# RodInDrawer: open a partly closed drawer, then put the target rod into it.
name: rod_in_drawer
description: Open a drawer and place one of two steel rods into it.
workspace:
  x: [0.25, 0.80]
  y: [-0.55, 0.55]
  z: [-0.005, 0.45]
transit_height: 0.18
table:
  size: [1.0, 1.2, 0.04]
  center: [0.50, 0.0]
rods:
  - {name: rod_0, color: red,  size: [0.20, 0.020, 0.020], mass: 0.628}
  - {name: rod_1, color: blue, size: [0.26, 0.018, 0.018], mass: 0.661}
drawer:
  # The chest stands on the table; the drawer slides along world +y (towards the
  # robot's centre line) when it opens. joint_position 0 = fully closed.
  chest_center: [0.50, -0.36]  # xy of the chest body
  chest_size: [0.36, 0.30, 0.12]   # low enough that the hand clears its top at the handle
  inner_size: [0.30, 0.26, 0.07]   # drawer tray, inside (x, y, depth)
  bottom_z: 0.03                   # height of the tray floor
  wall: 0.01
  front_size: [0.34, 0.012, 0.10]  # front panel at the tray's +y end
  handle_size: [0.14, 0.014, 0.014] # bar along x, 0.05 in front of the panel (room for a finger)
  handle_offset: 0.05
  handle_z: 0.09                   # height of the handle's axis: the palm (0.037 above the grasp frame) clears the chest top
  slide: [0.0, 0.22]               # joint range (m)
  friction: 2.0                    # N, Coulomb friction of the slide
  damping: 8.0                     # N s/m
start:
  rod_x: [0.40, 0.62]
  rod_y: [0.12, 0.32]            # sampled uniformly, then rejected where a rod or the hand picking it would
                                 # overlap the chest or the drawer at full opening (Task.keep_out): the handle
                                 # then reaches y = 0.079, so only rods lying along x start near y = 0.12
  rod_yaw: [-1.5708, 1.5708]
  hand_footprint: [0.064, 0.208]   # the Panda hand's collision extent along / across a grasped rod (arm model; a test checks it)
  view_margin: 0.03              # rods lie this far inside the overhead camera's view
  min_rod_gap: 0.05
  ee_position: [0.30, 0.0, 0.40]   # grasp frame at the start: above the table, out of the overhead view of the rods
  gripper_width: 0.08             # open
  drawer_opening: [0.0, 0.04]
generators:          # the task-oriented skill parameters (skills.py); they set the planner's branching
  pick:
    count: 5                     # grasp points: the centre, each end (less end_inset), half way out each side
    end_inset: 0.01
  drop:                          # release poses that place the held rod (its offset in the hand included)
    count: 5                     # candidates: offsets x heights, heights-major, the first `count`
    offsets: [[0.0, 0.0], [-0.05, 0.0], [-0.03, 0.0], [0.03, 0.0], [0.0, 0.02], [0.0, -0.02]]   # rod centre from the region's centre (m), along the rod
                                 # (+ towards its raised end: a rod pivoted in an end grasp topples that way) and across it
    heights: [0.015, 0.04]       # the rod's lowest point this far above the rim (m)
    finger_reach: 0.035          # the closed fingers' outer faces from the rod's axis: they stay inside the region too
    edge_margin: 0.005           # the rod's and the fingers' footprint keep this far inside the region
  open_drawer:
    count: 3
    pulls: [0.15, 0.14, 0.17, 0.16, 0.155]   # pull lengths (paper: 0.14-0.17 m), the first `count`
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
models: [simulator, analytical_pick_place, analytical_drawer]   # slowest to fastest: the planner's order (anchor first)
skills: [pick, lift_and_drop, open_drawer]
planner:
  weights: [10.0, 1.1, 1.0]
  eps: 10.0                    # paper: 10 in RodInDrawer
  timeout_s: 300.0
  max_expansions: 10000
  duplicate_tolerance: 0.05
  d_max: {pick: 0.03, lift_and_drop: 0.08, open_drawer: 0.06}
  drawer_open_target: 0.14     # the heuristic counts how far the drawer still is from this opening (m)
