# Options of the transition models (defaults; make_model(name, **options) overrides them).
analytical_pick_place:
  # Batches smaller than this are predicted one state at a time (the scalar implementation,
  # analytical_scalar.py): below it the arrays' fixed cost is more than they save.
  scalar_below: 4
  # A rod released this far below a surface's top still lands on top of it (the release pose is
  # a little low, or the rod rests on a rim it was lowered onto).
  support_tolerance: 0.02
analytical_drawer:
  scalar_below: 4          # as for analytical_pick_place
  # The fingers are "at the handle" (the drawer front is rigidly attached to the gripper) when the
  # grasp point lies within the handle's length along x and within these of its axis.
  handle_tolerance_y: 0.02   # m; the open fingers span 0.08, the bar is 0.014 thick
  handle_tolerance_z: 0.02   # m
  handle_tolerance_yaw: 0.5236  # rad (30 deg): the fingers must close across the bar
simulator:
  # Processes a batch is spread over, this one included: 0 = one per core, 1 = serial (no
  # worker processes). A batch of one always runs in the calling process.
  workers: 0
  chunk_size: 2            # predictions per chunk of a batch (each process takes chunks as it frees up)
  chunks_per_worker: 4     # a batch is cut in workers x this many chunks, taken as each process frees up
  # Cheaper and less faithful than the emulated world (see simulator.py): these are its numbers.
  timestep: 0.005          # s (the emulated world: 0.002)
  solver_iterations: 30
  cone: pyramidal          # friction cone (the emulated world: elliptic)
  impratio: 1              # friction-to-normal impedance ratio (the emulated world: 10)
  noslip_iterations: 0     # post-solve pass against creeping contacts (the emulated world: 20)
  pad_condim: 3            # finger pads' contact dimension: 3 no torsional friction, 4 with it (the emulated world: 6)
  grip_force: 20.0         # N per finger at the force limit (the emulated world's value)
  finger_kp: 2000.0        # N/m, the fingers' width servo
  ee_kp: 3000.0            # N/m, end-effector attractor on x, y, z
  ee_armature: 1.0         # kg, added to each attractor joint (keeps the coarse step stable)
  yaw_kp: 60.0             # N m/rad, attractor on yaw
  yaw_armature: 0.02       # kg m^2
  ee_speed: 0.5            # m/s, mean speed of the attractor along a straight segment
  yaw_speed: 2.0           # rad/s
  track_time: 0.05         # s, after each segment, for the servos to catch up
  close_time: 0.25         # s, closing on a rod or the handle
  hold_time: 0.05          # s, a held rod settling between the fingers before moving
  release_time: 0.15       # s, opening the fingers
  settle_time: 0.3         # s at most, after a pick or a pull, for the rods to come to rest
  max_fall_time: 1.0       # s at most, after a release, for the rods to come to rest
  rest_speed: 0.01         # m/s or rad/s: a rod slower than this is at rest
