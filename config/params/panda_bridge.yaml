/**:
  ros__parameters:
    backend: mujoco          # mujoco | franka_interface
    task: rod_in_box         # scene loaded at start; reset_scene may switch it
    seed: 0
    real_time_factor: 0.0    # 0: as fast as possible; 1.0: real time
    state_rate_hz: 20.0      # true_state, robot_state and joint_states
    camera_rate_hz: 2.0      # images between events (also rendered after every reset and skill)
    publish_cameras: true
    publish_arm_frames: true # /tf: panda_link0..8, panda_hand, fingers, panda_hand_tcp from each joint state
    camera_width: 640
    camera_height: 480
    disturbance: none        # emulation only: first_drop_slips makes each scene's first drop lose its rod (evaluating closed loop)
