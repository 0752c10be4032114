# The emulated Panda's servos and skill controllers (panda_emulation/emulator.py).
# The world's physics set (solver, friction, grip force) and cameras live in mde_core's config/world.yaml.
model:
  arm_kp: [870, 870, 870, 870, 120, 120, 120]     # position servos (gymnasium-robotics Panda)
  arm_force: [87, 87, 87, 87, 12, 12, 12]         # Nm, the real Panda's torque limits
  arm_damping: [100, 100, 100, 100, 10, 10, 10]   # joint viscous damping (feed-forward cancels the lag)
  arm_armature: 0.1
  finger_kp: 5000.0          # N/m: saturates at the grip force 4 mm before the target
  finger_damping: 60.0
  finger_armature: 0.02
  pad_half: [0.009, 0.005, 0.0095]    # finger pad half extents (m): 18 x 19 mm contact face
  pad_solref: [0.01, 1.0]
  pad_solimp: [0.95, 0.99, 0.001]
control:
  rate_hz: 500               # one IK update per physics step (timestep 0.002)
  ik_damping: 0.03
  null_gain: 0.05
  sag_gain: 4.0              # 1/s, integral on the grasp frame's position error (payload sag)
  sag_limit: 0.008           # m
  rest_posture: [0.0, -0.6, 0.0, -2.4, 0.0, 0.2, 0.0]   # IK seed of the home pose, model joint values (no JOINT_OFFSETS)
  transit_speed: 0.30        # m/s peak, between poses at the transit height
  approach_speed: 0.15       # m/s peak, descending to a grasp or release pose
  lift_speed: 0.20
  pull_speed: 0.08           # m/s peak, pulling the drawer
  angular_speed: 1.5         # rad/s peak
  position_tolerance: 0.003  # m: a move has converged ...
  angle_tolerance: 0.03      # rad ...
  settle_speed: 0.02         # m/s ... and the grasp frame has stopped
  settle_time_limit: 0.8     # s after the trajectory's end: the phase ends anyway (blocked by contact)
  finger_speed: 0.10         # m/s of gripper width
  grasp_time_limit: 1.5      # s
  drawer_pregrasp_width: 0.045   # fingers fit between the handle bar and the drawer front
  settle_after_reset: 0.3    # s of physics after placing the objects
  cancel_hold_time: 0.15     # s the arm is held after a cancel before returning
