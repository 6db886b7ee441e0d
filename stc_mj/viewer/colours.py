"""One colour per meaning, in every figure, render, viewer overlay and report page.

The plan (what the optimiser found) is green and MuJoCo's replay magenta everywhere: in the
viewer's ghost and traces, the floor-force arrows, the plots and report.html's animation
(colours the lamp's own red, blue and yellow links do not use). Controls and coordinates get
their own palettes, which hold neither green nor magenta, so that a control's line is never
read as the replay. Matplotlib colours are hex strings; MuJoCo's are RGBA in 0..1.
"""

from __future__ import annotations

PLAN_RGBA = (0.1, 0.75, 0.25, 1.0)
REPLAY_RGBA = (0.9, 0.15, 0.85, 1.0)


def hex_colour(rgba: tuple[float, ...]) -> str:
    """'#rrggbb' of an RGBA (or RGB) colour in 0..1."""
    return "#" + "".join(f"{round(255 * min(max(c, 0.0), 1.0)):02x}" for c in rgba[:3])


PLAN = hex_colour(PLAN_RGBA)
REPLAY = hex_colour(REPLAY_RGBA)
DIVERGED = "#d62728"  # where a replay diverged; a control flagged on its bound
THRESHOLD = "#000000"  # a verdict's threshold, dotted
TARGET = "#404040"  # a path objective's target curve, dashed
KEYFRAME = "#7f7f7f"  # keyframe instants, dash-dotted
# Controls (k1, k2, ... or the actuators): blue, orange, brown, cyan, olive, grey, then again.
CONTROLS = ("#1f77b4", "#ff7f0e", "#8c564b", "#17becf", "#bcbd22", "#595959")
# Coordinates where one line is drawn per coordinate (the deviation of each angle).
COORDINATES = ("#393b79", "#ad494a", "#8c6d31", "#17becf", "#1f77b4", "#ff7f0e")


def control_colour(j: int) -> str:
    """The colour of control j in every figure."""
    return CONTROLS[j % len(CONTROLS)]


def coordinate_colour(k: int) -> str:
    """The colour of coordinate k where each coordinate has its own line."""
    return COORDINATES[k % len(COORDINATES)]
