"""Play back a run folder: interactive viewer, headless frames/MP4/strip PNG, and plots."""
