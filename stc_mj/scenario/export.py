"""A thesis example written out as a scenario file."""

from __future__ import annotations

from typing import Any

from ..thesis.examples import DURATION, FINAL_POSE, mode_settings, thesis_example
from ..units import thesis_coords


def example_scenario(
    name: str,
    *,
    mode: str = "default",
    transcription: str = "hermite_simpson",
    backend: str = "mujoco",
) -> str:
    """A thesis example written out as a scenario file (TOML text)."""
    import tomli_w

    ex = thesis_example(name)
    settings = mode_settings(mode)
    coords = thesis_coords(len(FINAL_POSE))
    data: dict[str, Any] = {
        "name": name,
        "duration": DURATION,
        "partitions": ex.partitions,
        "objective": ex.objective,
        "transcription": transcription,
        "backend": backend,
        "mode": mode,
        "floor": True,
        "initial": dict(zip(coords, map(float, ex.initial_pose), strict=True)),
        "final": dict(zip(coords, map(float, FINAL_POSE), strict=True)),
        "stiffness": {
            "lower": settings["ctrl_lower"][0],
            "upper": settings["ctrl_upper"][0],
            "guess": settings["ctrl_guess"][0],
        },
        "resolution": {
            "omega_h": settings["max_stiffness_omega_h"] or False,
            "angle_step": settings["max_angle_step"] or False,
            "step": DURATION / ex.partitions,
        },
        "solver": {"max_iter": 1000, "tol": 1e-6},
    }
    if ex.objective != "power":
        data["path"] = {"p1": [1.0, 1.0], "p2": [3.0, 1.5], "timing": "arc_length"}
    head = (
        f"# Thesis example {name}: {ex.objective}, initial angles "
        f"{', '.join(f'{a:g}' for a in ex.initial_angles_deg)} deg, {ex.partitions} "
        f"partitions.\n# Units: x0, y0 in metres; q1..q3 absolute angles in degrees; "
        "stiffness in N.m/rad.\n"
    )
    return head + tomli_w.dumps(data)
