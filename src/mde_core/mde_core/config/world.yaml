# The emulated world's physics set and fixed cameras: their one home. The emulator
# (panda_emulation/emulator.py) builds its scene with them; the others read them from here:
# - mde_core.tasks.world_config(): the tasks' start distribution keeps the rods in the overhead
#   camera's view, the simulator model's scene takes the wood density (and overrides the rest
#   with its own, cheaper set: models.yaml), the franka backend takes the grip force;
# - perception gets the cameras from the bridge's camera_info, never from a file.
physics:             # scene_mjcf.py; see src/panda_emulation/README.md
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
  offscreen_width: 640         # the renderer's buffer (the emulator raises it to the camera size)
  offscreen_height: 480
cameras:
  overhead: {pos: [0.50, -0.12, 1.00], fovy: 45.0, aspect: 1.3333}   # straight down, image right = world -y; aspect of 640 x 480
# What the emulated cameras do to their exact images (panda_emulation/sensor_model.py, which states
# each parameter and its source): none | d435 (a RealSense D435-class RGB-D camera: depth noise
# growing with range squared, mm quantisation, invalid and flying pixels, colour noise), the
# default, as a lab's cameras are; `none` for the exact images a test of perception's own accuracy
# needs. The bridge's and the lab's sensor_model parameters and EmulatedWorld(sensor_model=...)
# override it. Perception is told the calibration ./mde calibrate estimated for the cell below
# (config/calibration/emulated.yaml); with `none`, the design poses (nominal.yaml).
sensor_model: d435
# Which cell: under a sensor model other than none, each camera truly sits off its design pose by
# a mounting error fixed by this seed (sensor_model.py: 3 mm / 0.3 deg the overhead camera, 1.5 mm /
# 0.25 deg the hand camera's hand-eye transform), the same in every task scene; `./mde calibrate`
# estimates it. EmulatedWorld(cell_seed=...) overrides it.
cell_seed: 0
