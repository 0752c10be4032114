# The franky lab: the hardware stack (hardware.yaml) unchanged but for the arm's backend and the
# lab's process. The bridge's franky backend talks libfranka's protocol (franky, libfranka 0.21.2)
# to franky-sim, which simulates an FR3 in MuJoCo with the task's scene (panda_lab franky_lab): the
# same path a lab's Panda or FR3 takes through franky, to a world the MDEs were not trained in
# (another arm, hand and controller). The cameras are the D435 cell's (as lab.yaml), with the
# calibration ./mde calibrate estimated for it. Lab only (nothing of the stack uses them):
# /lab/reset_scene, /lab/true_state, /lab/fault, /lab/real_time. One task per lab process
# (franky-sim compiles its scene once): this file is rod_in_box's, franky_lab_drawer.yaml
# rod_in_drawer's.
name: franky_lab
include: hardware.yaml
nodes:
  - name: panda_bridge
    # franky_motion_timeout_s: the simulated FR3 keeps a fraction of real time on a loaded machine,
    # and a pull that takes 3 s on the arm took over 30 s of wall clock in a suite run
    parameters: {backend: franky, franky_address: lab, publish_arm_frames: false, franky_motion_timeout_s: 120.0}
  - name: calibration_publisher
    parameters: {calibration_file: config/calibration/emulated.yaml}   # ./mde calibrate's estimate for the emulated cell
  - name: lab
    package: panda_lab
    executable: franky_lab
    params: config/params/lab.yaml
    # franky-sim's 1 kHz loop is Python: on 2 cores beside the whole stack and two D435 cameras at
    # 3 Hz it kept 0.04-0.86 of real time (bench/results/lab_franky_rtf1.md), and motions,
    # grasps and perception then ran out of their wall-clock timeouts. The world runs at half speed
    # here, with the cameras at 2 Hz; set real_time_factor 1.0 where more cores allow (a real arm
    # moves in real time). /lab/real_time says what the loop keeps.
    parameters: {real_time_factor: 0.5, overhead_camera_rate_hz: 2.0, hand_camera_rate_hz: 2.0}
    respawn: false
    ready:
      services: [/lab/reset_scene]
      topics: [/lab/true_state, /camera/overhead_camera/color/image_raw]
