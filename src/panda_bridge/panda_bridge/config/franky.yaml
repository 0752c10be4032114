# The franky backend's numbers (panda_bridge/franky_backend.py, FrankySkillConfig): a Panda or an
# FR3 over libfranka's protocol. The skills' phases themselves are mde_core.skills.PHASES; the
# grasp force is the emulated squeeze (twice the world file's per-finger physics.grip_force), so
# that the grasp the models and MDEs learned holds on the arm too.
skills:
  # franky's relative dynamics factor per kind of move (velocity, acceleration and jerk limits
  # of the arm scaled by it)
  dynamics: {transit: 0.15, approach: 0.08, lift: 0.10, pull: 0.05}
  gripper_speed: 0.05          # m/s
  # the grasp: close towards 0 and squeeze; a grasp whose fingers stop within these of 0 counts
  # as done (the width check after it tells whether the rod is between them)
  grasp_epsilon_inner: 0.005
  grasp_epsilon_outer: 0.04
  drawer_pregrasp_width: 0.045 # m, the fingers fit between the handle bar and the drawer front
  motion_timeout_s: 30.0       # a move that has not ended by then is stopped and reported
  # a tool move (calibration) is sent with libfranka's elbow (joint 3's position, rad) held here
  # first; left to the arm, the redundant joints drift from move to move over a calibration's
  # circle of poses until joints 1 and 3 reach their limits (franky-sim, 2026-12-24). Where the
  # held elbow ends short of the pose, the move is sent once more with the elbow the arm's own.
  # 0 is the FR3's and the Panda's ready pose. null: never held.
  tool_elbow: 0.0
collision:
  # libfranka's collision behaviour (set_collision_behavior): above these the arm stops with a
  # reflex. franky's own defaults are 20 Nm and 30 N; a drawer pull needs more.
  torque_thresholds: [40, 40, 36, 36, 32, 28, 24]   # Nm, joints 1-7
  force_thresholds: [60, 60, 60, 30, 30, 30]        # N (x, y, z), Nm (about x, y, z)
