# Options of the transition models (defaults; make_model(name, **options) overrides them).
analytical_pick_place:
  # A rod released this far below a surface's top still lands on top of it (the release pose is
  # a little low, or the rod rests on a rim it was lowered onto).
  support_tolerance: 0.02
analytical_drawer:
  # The fingers are "at the handle" (the drawer front is rigidly attached to the gripper) when the
  # grasp point lies within the handle's length along x and within these of its axis.
  handle_tolerance_y: 0.02   # m; the open fingers span 0.08, the bar is 0.014 thick
  handle_tolerance_z: 0.02   # m
  handle_tolerance_yaw: 0.5236  # rad (30 deg): the fingers must close across the bar
simulator:
  timestep: 0.005          # s; coarser than the emulated world's
  grip_force: 40.0         # N, force limit of each finger's position servo
  finger_kp: 2000.0        # N/m, finger position servo gain
  ee_kp: 4000.0            # N/m (N m/rad for yaw), end-effector attractor gain
  ee_speed: 0.5            # m/s, speed of the attractor along the path
  settle_time: 0.3         # s, after closing and after releasing
  max_fall_time: 1.0       # s, at most this long waiting for released objects to come to rest
