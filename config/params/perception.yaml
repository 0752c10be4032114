/**:
  ros__parameters:
    task: rod_in_box         # scene model at start; /panda_bridge/task (emulation) switches it on every reset
    rate_hz: 2.0             # world_state between camera frames
    colour_only_cameras: ''  # comma-separated cameras without depth: rods placed with the table plane
