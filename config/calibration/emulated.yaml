# Estimated by `./mde calibrate --cell-seed 0 --poses 12` on the emulated cell (2026-12-17; sensor model d435):
# a checkerboard on the table seen by the wrist camera from the arm's poses (hand-eye transform and the
# target's pose, least squares on the reprojection error) and by the overhead camera (its corners and
# its face's depth); from the images, camera_info and the arm's grasp-frame poses only.
# Reprojection error (rms, max):
#   overhead_camera: 0.098 px, 0.182 px over 8/8 images
#   hand_camera: 0.073 px, 0.352 px over 12/12 images
# Against the emulator's true poses (emulation only; the design was off by 3.00 mm / 0.300 deg, 1.50 mm / 0.250 deg):
#   overhead_camera: 0.045 mm, 0.0052 deg
#   hand_camera: 0.044 mm, 0.0152 deg
# The overhead camera in world, the hand camera in the grasp frame (panda_hand_tcp).
overhead_camera:
  mount: world
  position: [0.49878, -0.122728, 0.99948]
  quaternion: [0.00145794, -0.70735123, 0.70685751, -0.00213703]
hand_camera:
  mount: grasp
  position: [-0.000933, -0.00114, -0.035071]
  quaternion: [0.70683755, 0.00155319, -0.00157153, 0.70737246]
