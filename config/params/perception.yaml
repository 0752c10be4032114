/**:
  ros__parameters:
    task: rod_in_box
    rate_hz: 2.0             # world_state between camera frames
