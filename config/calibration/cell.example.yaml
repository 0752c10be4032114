# A cell's camera calibration, as `./mde calibrate --cell` writes it (config/calibration/cell.yaml,
# which config/stack/hardware.yaml's calibration_publisher sends on /tf_static). Copy this file to
# cell.yaml and put the cell's design poses in it to aim the first calibration (or pass it with
# --nominal); --cell then replaces it with its estimate, and keeps this one beside it, renamed with
# its date (cell.<YYYY-MM-DDTHHMMSS>.yaml). Units: metres; quaternions w x y z; docs/calibration.md.
# The values below are one run's on the simulated lab (config/stack/lab.yaml, D435 cameras).
#
# `calibration`: not a camera. How the file was made; nothing of the stack reads it (perception
# and calibration_publisher skip it), a person and the next `./mde calibrate --cell` do.
calibration:
  date: '2026-12-23T20:37:57Z'      # when it was estimated (UTC)
  made_by: mde calibrate --cell     # the command that wrote it
  target: ChArUco 9x7 squares of 36 mm, 27 mm markers (DICT_4X4_50)   # the board it was seen on (mde_core.charuco)
  poses: 12                         # wrist-camera images used: one per arm pose over the board
  overhead_frames: 8                # overhead-camera frames of the still board, averaged
  residuals_px:                     # reprojection error of the board's corners under the estimate, per
    overhead_camera: {rms: 0.1891, max: 0.601, images: 8/8}     # camera: rms and largest (px), and
    hand_camera: {rms: 0.1256, max: 0.4133, images: 12/12}      # images the board was found in / taken
  methods:                          # how each camera was solved (OpenCV's solver, and any refinement)
    hand_camera: OpenCV calibrateRobotWorldHandEye (SHAH), refined by least squares on the reprojection error
    overhead_camera: OpenCV solvePnP on the corners averaged over the frames, refined with the board face's depth (least squares)
  # true_pose_error: on a simulated lab only (its /lab/true_camera_poses): the estimate against the
  # lab's true camera poses, mm and deg. A real cell has no such entry.
  true_pose_error:
    overhead_camera: {mm: 0.7514, deg: 0.03816}
    hand_camera: {mm: 0.016, deg: 0.01437}
# One entry per camera, named as perception names it (overhead_camera, hand_camera):
overhead_camera:
  mount: world                      # a fixed camera: its pose in `world` (the robot's base frame on the table top, z up)
  position: [0.498959, -0.123432, 0.999333]                     # the colour optical frame's origin in world (m)
  quaternion: [0.0016294, -0.70740491, 0.70680413, -0.00188654]  # w x y z: the optical frame (OpenCV axes: x right,
                                                                  # y down, z along the view) in world
hand_camera:
  mount: grasp                      # on the hand: its pose in the grasp frame (panda_hand_tcp, between the fingertips;
                                    # frankapy's franka_tool, libfranka's TCP): the hand-eye transform
  position: [-0.000924, -0.001144, -0.035099]                   # the optical frame's origin in the grasp frame (m)
  quaternion: [0.70700961, 0.00154598, -0.00153346, 0.70720058]  # w x y z: the optical frame in the grasp frame
