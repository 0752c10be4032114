"""panda_bridge."""
