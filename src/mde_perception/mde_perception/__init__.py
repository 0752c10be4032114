"""mde_perception."""
