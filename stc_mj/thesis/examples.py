"""The thesis's 27 examples as frozen records, and the Problems they define.

All examples: duration 2 s, base from (0, 0) to (4, 0) m, final absolute angles (90, 45, 0) deg;
initial angles by pose number: 1 = (90, 60, 45), 2 = (120, 60, 45), 3 = (150, 60, 45) deg;
partitions by letter: a = 8, b = 16, c = 32. Data: the packaged copy of the thesis's examples.csv
(status, objective value, CPU seconds and iterations as the thesis reported them).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from functools import cache
from importlib import resources

import numpy as np

from ..options import Scenario, SolveOptions
from ..problem import Problem
from ..units import thesis_to_qpos

DURATION = 2.0
FINAL_POSE = (4.0, 0.0, 90.0, 45.0, 0.0)  # thesis units: m, m, deg, deg, deg
THESIS_STIFFNESS = (0.0, 1000.0)  # N.m/rad, the thesis's mechanical bounds
THESIS_STIFFNESS_GUESS = 10.0  # N.m/rad
MODES = ("default", "thesis")
RESOLVED_OMEGA_H = 0.25  # default mode: spring natural frequency x step, at most (rad)
RESOLVED_ANGLE_STEP = 0.25  # default mode: change of any absolute angle per step, at most (rad)


@dataclass(frozen=True)
class Example:
    """One thesis example (a row of data/thesis/examples.csv) and the results it reported.

    initial_angles_deg: q1..q3 absolute (deg); thesis_objective (nan if unreported),
    thesis_cpu_s (s, nan if unreported), thesis_iterations (-1 if unreported).
    """

    name: str
    objective: str
    initial_angles_deg: tuple[float, float, float]
    partitions: int
    thesis_status: str
    thesis_objective: float
    thesis_cpu_s: float
    thesis_iterations: int

    @property
    def initial_pose(self) -> tuple[float, ...]:
        """Thesis units: x0, y0 (m), q1..q3 absolute (deg)."""
        return (0.0, 0.0, *self.initial_angles_deg)


@cache
def examples() -> dict[str, Example]:
    """All thesis examples by name, in the order of data/thesis/examples.csv (cached)."""
    text = (resources.files("stc_mj") / "data" / "thesis" / "examples.csv").read_text()
    out = {}
    for row in csv.DictReader(text.splitlines()):
        out[row["name"]] = Example(
            name=row["name"],
            objective=row["objective"],
            initial_angles_deg=(
                float(row["q1_init_deg"]),
                float(row["q2_init_deg"]),
                float(row["q3_init_deg"]),
            ),
            partitions=int(row["partitions"]),
            thesis_status=row["thesis_status"],
            thesis_objective=float(row["thesis_objective"])
            if row["thesis_objective"]
            else float("nan"),
            thesis_cpu_s=float(row["thesis_cpu_s"]) if row["thesis_cpu_s"] else float("nan"),
            thesis_iterations=int(row["thesis_iterations"]) if row["thesis_iterations"] else -1,
        )
    return out


def thesis_example(name: str) -> Example:
    """The thesis's record of example `name` (its definition and the results it reported)."""
    table = examples()
    if name not in table:
        raise ValueError(f"unknown example '{name}'; accepted: {', '.join(table)}")
    return table[name]


def mode_settings(mode: str) -> dict:
    """Fields a mode sets: stiffness bounds and guess (N.m/rad), resolution bounds (ctrl_guess
    belongs to the solve options, the rest to the problem)."""
    if mode not in MODES:
        raise ValueError(f"unknown mode '{mode}'; accepted: {', '.join(MODES)}")
    if mode == "thesis":
        return dict(
            ctrl_lower=(THESIS_STIFFNESS[0],) * 2,
            ctrl_upper=(THESIS_STIFFNESS[1],) * 2,
            ctrl_guess=(THESIS_STIFFNESS_GUESS,) * 2,
            max_stiffness_omega_h=None,
            max_angle_step=None,
            bound_ctrl_interpolant=False,
        )
    return dict(
        ctrl_lower=(THESIS_STIFFNESS[0],) * 2,
        ctrl_upper=(THESIS_STIFFNESS[1],) * 2,
        ctrl_guess=(0.0, 0.0),
        max_stiffness_omega_h=RESOLVED_OMEGA_H,
        max_angle_step=RESOLVED_ANGLE_STEP,
    )


def get_example(
    name: str,
    *,
    mode: str = "default",
    transcription: str = "hermite_simpson",
    backend: str = "mujoco",
    partitions: int | None = None,
    max_iter: int = 1000,
    tol: float = 1e-6,
) -> Scenario:
    """Thesis example `name` as a Scenario (its Problem in the given mode, see MODES and the
    README, and the options it is solved with: its own partitions unless given)."""
    ex = thesis_example(name)
    settings = mode_settings(mode)
    ctrl_guess = settings.pop("ctrl_guess")
    problem = Problem(
        duration=DURATION,
        initial_qpos=tuple(thesis_to_qpos(np.array(ex.initial_pose))),
        final_qpos=tuple(thesis_to_qpos(np.array(FINAL_POSE))),
        name=name,
        objective=ex.objective,
        mode=mode,
        # the bounds belong to the example's own mesh, whatever mesh it is solved on
        resolution_step=DURATION / ex.partitions if settings["max_stiffness_omega_h"] else None,
        **settings,
    )
    options = SolveOptions(
        partitions=partitions if partitions is not None else ex.partitions,
        transcription=transcription,
        backend=backend,
        ctrl_guess=ctrl_guess,
        max_iter=max_iter,
        tol=tol,
        lower_bound="off" if mode == "thesis" else "try",  # the thesis's NLP as published
    )
    return Scenario(problem, options)


example_problem = get_example  # the name of earlier versions
