"""stc_mj.dynamics."""
