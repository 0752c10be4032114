# The real Panda's skill numbers (frankapy; panda_bridge/backends.py FrankaSkillConfig). The
# skills' phases themselves are mde_core.skills.PHASES; the grasp force is the emulated squeeze
# (twice the world file's per-finger physics.grip_force: frankapy's goto_gripper takes the whole
# hand's force), so that the grasp the models and MDEs learned holds on the real arm too.
skills:
  transit_speed: 0.15          # m/s average for goto_pose durations (slower than the emulation)
  approach_speed: 0.08         # descending to a grasp or release pose
  lift_speed: 0.08             # rising to the transit height
  pull_speed: 0.05             # pulling the drawer
  min_duration: 1.0            # s, the shortest goto_pose
  gripper_speed: 0.04          # m/s, frankapy's default
  # franka_gripper's grasp tolerances around the rod's perceived width (frankapy's defaults, 0.08,
  # take any width): perception has the width to a few millimetres. frankapy does not report the
  # grasp's result; the backend reads the width after it instead (HELD_WIDTH_TOL).
  grasp_epsilon_inner: 0.005   # m
  grasp_epsilon_outer: 0.01    # m
  # The drawer pull's Cartesian impedance, N/m along x, y, z and Nm/rad about them (frankapy's
  # default is [3000, 3000, 3000, 300, 300, 300]). The hand holds the handle while the drawer runs
  # on its slide, and the commanded straight line never lies exactly on the slide: the handle is
  # perceived a few millimetres off, and the slide has play. At the default stiffness a 5 mm
  # mismatch presses 15 N sideways into the handle and the slide, which binds the drawer, wrenches
  # the grasp and can trip a reflex. At 600 N/m the same mismatch is 3 N, and the arm still pulls
  # the drawer's few newtons of friction with a lag of a centimetre or less; the soft rotation lets
  # the hand turn with the handle instead of twisting it.
  pull_cartesian_impedances: [600, 600, 600, 50, 50, 50]
  drawer_pregrasp_width: 0.045 # m, the fingers fit between the handle bar and the drawer front
