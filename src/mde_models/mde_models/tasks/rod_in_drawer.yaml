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
  chest_size: [0.36, 0.30, 0.14]
  inner_size: [0.30, 0.26, 0.07]   # drawer tray, inside (x, y, depth)
  bottom_z: 0.03                   # height of the tray floor
  wall: 0.01
  front_size: [0.34, 0.012, 0.10]  # front panel at the tray's +y end
  handle_size: [0.14, 0.014, 0.014] # bar along x, 0.035 in front of the panel
  handle_offset: 0.035
  handle_z: 0.08                   # height of the handle's axis
  slide: [0.0, 0.22]               # joint range (m)
  friction: 2.0                    # N, Coulomb friction of the slide
  damping: 8.0                     # N s/m
start:
  rod_x: [0.40, 0.62]
  rod_y: [0.06, 0.22]
  rod_yaw: [-1.5708, 1.5708]
  min_rod_gap: 0.05
  ee_position: [0.40, 0.0, 0.30]   # grasp frame at the start (above the table, clear of all)
  gripper_width: 0.08             # open
  drawer_opening: [0.0, 0.04]
models: [analytical_pick_place, analytical_drawer, simulator]
skills: [pick, lift_and_drop, open_drawer]
