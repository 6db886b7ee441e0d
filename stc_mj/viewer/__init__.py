"""Play back a run folder: interactive viewer, headless frames / MP4 / strip PNG, and plots.

- playback: trajectory time -> pose (the transcription's interpolant; the MuJoCo replay) and
  the pure playback-state model with its keymap.
- colours: one colour per meaning (plan green, replay magenta) in every picture.
- scene: ghost lamp, base-point traces and the side camera, for any mjvScene.
- render: offscreen OpenGL (MUJOCO_GL, default egl without a display), MP4 and strip PNG.
- viewer: `view(run_dir)` in mujoco.viewer (needs a display).
- plots: `plot_run(run_dir)` figures from the run folder's files.
- commands: the `view`, `render` and `plot` subcommands for stc_mj.cli.
"""

from .playback import (
    KEYMAP,
    PlaybackState,
    advance,
    frame_times,
    handle_key,
    keymap_text,
    load_run,
    planned_pose,
    poses_at,
    simulated_pose,
)
from .plots import plot_run
from .render import GLUnavailableError, render_frames, write_mp4, write_strip_png
from .viewer import view

__all__ = [
    "KEYMAP",
    "GLUnavailableError",
    "PlaybackState",
    "advance",
    "frame_times",
    "handle_key",
    "keymap_text",
    "load_run",
    "planned_pose",
    "plot_run",
    "poses_at",
    "render_frames",
    "simulated_pose",
    "view",
    "write_mp4",
    "write_strip_png",
]
