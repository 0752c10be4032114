# The real Panda's skill numbers (frankapy; panda_bridge/backends.py FrankaSkillConfig). The
# skills' phases themselves are mde_core.skills.PHASES; the grip force is the emulated world's
# (world.yaml physics.grip_force), so that the models' grasp physics holds on the real arm too.
skills:
  transit_speed: 0.15          # m/s average for goto_pose durations (slower than the emulation)
  approach_speed: 0.08         # descending to a grasp or release pose
  lift_speed: 0.08             # rising to the transit height
  pull_speed: 0.05             # pulling the drawer
  min_duration: 1.0            # s, the shortest goto_pose
  gripper_speed: 0.04          # m/s, frankapy's default
  drawer_pregrasp_width: 0.045 # m, the fingers fit between the handle bar and the drawer front
