"""stc_mj.thesis."""
