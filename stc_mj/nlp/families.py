"""The order of the NLP's constraint families: the rows of g are laid out family by family
(nlp/constraints.py for the motion, nlp/stance.py for contact)."""

from __future__ import annotations

from collections.abc import Callable

from .constraints import (
    Block,
    Context,
    angular_speed,
    control_hull,
    control_midpoints,
    defects,
    dynamics,
    floor,
    joint_ranges,
    keyframes,
    phase_durations,
    poses,
)
from .stance import friction_cone, impacts, stance_pins

# In this order the rows of g are laid out (dynamics second: as before the split).
FAMILIES: tuple[Callable[[Context], list[Block]], ...] = (
    defects,
    dynamics,
    poses,
    keyframes,
    floor,
    joint_ranges,
    control_hull,
    control_midpoints,
    angular_speed,
    friction_cone,
    stance_pins,
    impacts,
    phase_durations,
)
