# A skill with its parameters.
string skill      # pick | lift_and_drop | open_drawer
string target     # object name (pick: a rod; lift_and_drop: box or drawer; open_drawer: drawer)
float64[] params  # pick, lift_and_drop: [x, y, z, yaw]; open_drawer: [x, start_y, z, yaw, end_y]
