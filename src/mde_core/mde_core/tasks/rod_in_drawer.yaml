# RodInDrawer: open a partly closed drawer, then put the target rod into it.
include: common.yaml  # workspace, transit height, table, rods and the shared settings
name: rod_in_drawer
description: Open a drawer and place one of two steel rods into it.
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
start:                # with common.yaml's
  rod_x: [0.40, 0.62]
  rod_y: [0.12, 0.32]            # sampled uniformly, then rejected where a rod or the hand picking it would
                                 # overlap the chest or the drawer at full opening (Task.keep_out): the handle
                                 # then reaches y = 0.079, so only rods lying along x start near y = 0.12
  drawer_opening: [0.0, 0.04]
generators:
  drop:
    offsets: [[0.0, 0.0], [-0.05, 0.0], [-0.03, 0.0], [0.03, 0.0], [0.0, 0.02], [0.0, -0.02]]   # rod centre from the region's centre (m)
  open_drawer:
    count: 3
    pulls: [0.15, 0.14, 0.17, 0.16, 0.155]   # pull lengths (paper: 0.14-0.17 m), the first `count`
models: [simulator, analytical_pick_place, analytical_drawer]   # slowest to fastest: the planner's order (anchor first)
skills: [pick, lift_and_drop, open_drawer]
planner:
  weights: [10.0, 1.1, 1.0]
  eps: 10.0                    # paper: 10 in RodInDrawer
  drawer_open_target: 0.14     # the heuristic counts how far the drawer still is from this opening (m)
collect:
  steps_per_episode: 5         # a pull, a pick and a drop, then a second pull and a pick
