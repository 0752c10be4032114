/**:
  ros__parameters:
    true_state_rate_hz: 5.0          # ghosts of the emulator's true state, at most this often
    write_search_png: true           # a PNG of each goal's search, <picture_dir>/<goal_id>.png
    picture_dir: runs/search         # the planner's record_dir: each PNG beside its record
    static_cameras: [overhead_camera]   # their optical frames go on /tf_static
    moving_cameras: [hand_camera]       # on /tf, with every frame
