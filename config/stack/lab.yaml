# The simulated lab: the hardware stack (hardware.yaml) unchanged, against a stand-in of the real
# cell (panda_lab): franka-interface's control PC moving the emulated Panda in a process of its
# own, RealSense-style camera drivers, and the table a person resets between trials. What differs
# from the real cell is this file alone: the lab node, the frankapy adapter holding the lab's
# FrankaArm (panda_lab.frankapy) instead of frankapy's, and the lab's calibration file. Lab only, for judging
# and resetting (nothing of the stack uses them): /lab/reset_scene, /lab/true_state, /lab/fault.
# The cameras as the world file has them: D435-class noise and invalid pixels, each camera mounted a
# few millimetres and tenths of a degree off its design pose (the world file's cell_seed), and the
# stack told the calibration ./mde calibrate estimated for that cell (config/calibration/emulated.yaml),
# never the true poses. lab_exact.yaml: exact cameras at their design poses.
name: lab
include: hardware.yaml
nodes:
  # frankapy's side of the link, as a cell runs it in frankapy's own ROS 1 environment, holding the
  # lab's FrankaArm (panda_lab.frankapy) instead of frankapy's; a socket of this ROS domain's own
  - name: frankapy_adapter
    command: [python, src/panda_bridge/panda_bridge/frankapy_adapter.py, --franka-module, panda_lab.frankapy,
              --listen, mde-frankapy-adapter-$ROS_DOMAIN_ID.sock]
    ros: false
    respawn: true
  - name: panda_bridge
    parameters: {frankapy_adapter: mde-frankapy-adapter-$ROS_DOMAIN_ID.sock}
  - name: calibration_publisher
    parameters: {calibration_file: config/calibration/emulated.yaml}   # ./mde calibrate's estimate for the emulated cell
  - name: lab
    package: panda_lab
    executable: lab
    params: config/params/lab.yaml
    respawn: false
    ready:
      services: [/lab/reset_scene]
      topics: [/lab/true_state, /camera/overhead_camera/color/image_raw]
