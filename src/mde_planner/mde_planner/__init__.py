"""mde_planner."""
