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
  min_rod_gap: 0.05            # closest approach of the two rods' axes
  ee_position: [0.40, 0.0, 0.30]   # grasp frame at the start (above the table, clear of all)
  gripper_width: 0.08             # open
models: [analytical_pick_place, simulator]
skills: [pick, lift_and_drop]
