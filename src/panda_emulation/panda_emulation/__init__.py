"""panda_emulation: the emulated world (MuJoCo), no ROS."""
