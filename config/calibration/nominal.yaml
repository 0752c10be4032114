# The emulated cell's design calibration: the cameras where the MJCF puts them, before any
# mounting error (bench/emulated_calibration.py; `./mde calibrate` starts from it). The overhead
# camera in world, the hand camera in the grasp frame. Regenerate with the script.
overhead_camera:
  mount: world
  position: [0.5, -0.12, 1.0]
  quaternion: [0.0, 0.70710678, -0.70710678, 0.0]
hand_camera:
  mount: grasp
  position: [0.0, 0.0, -0.0354]
  quaternion: [0.70710678, 0.0, 0.0, 0.70710678]
