"""The unpowered reference: does a flight with every spring at ~0 exist between the same poses,
and does MuJoCo reproduce it? When it does, its power is 0, the power objective's lower bound,
so every powered "optimum" between those poses is a local minimum.

A solve of its own (run by the CLI and the sweep beside `validate`, which solves nothing), on
the same backend family as every default solve: MuJoCo's inverse dynamics with exact-Hessian
steps, Hermite-Simpson, on the plan's mesh. Only planar chains (the lamp, a [figure]) have it:
for other models "unpowered" is not a meaningful reference (a fixed base hangs still).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..options import Scenario, SolveOptions
from ..outcome import Status, Verdict
from ..problem import Problem
from ..solution import Solution
from .verdict import Thresholds, Validation, json_safe, validate

UNPOWERED_CTRL = 1e-9  # N.m/rad: the springs' upper bound in the reference (0 would be lo = hi)


@dataclass(frozen=True)
class Reference:
    """The reference's outcome; deviations of its MuJoCo replay in m and deg."""

    status: Status
    iterations: int
    objective: float
    solve_seconds: float
    verdict: Verdict | None = None
    max_base_deviation_m: float = math.nan
    max_angle_deviation_deg: float = math.nan
    takeoff_qvel: tuple[float, ...] = ()
    plan_objective: str = "power"  # the plan's objective (the bound is the power objective's)
    is_the_plan: bool = False  # the plan is itself the unpowered flight: no solve of its own

    @property
    def exists(self) -> bool:
        """An unpowered flight between the poses was found (the solve converged)."""
        return self.status is Status.CONVERGED

    @property
    def summary(self) -> str:
        """One sentence for the verdict's reasons."""
        if not self.exists:
            return (
                f"no unpowered flight found between these poses ({self.status.value}): the "
                "power objective's lower bound 0 may not be reachable"
            )
        bound = (
            "power 0, the power objective's lower bound"
            if "power" in self.plan_objective
            else "springs at 0; with this objective it is a reference motion, not a bound"
        )
        which = " (the plan itself, every control exactly 0)" if self.is_the_plan else ""
        return (
            f"an unpowered flight ({bound}) exists between these poses{which}; MuJoCo replays "
            f"it to {self.max_base_deviation_m:.2g} m / {self.max_angle_deviation_deg:.2g} deg "
            f"({self.verdict})"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready, with the summary sentence."""
        d = dataclasses.asdict(self)
        d["status"] = self.status.value
        d["verdict"] = None if self.verdict is None else self.verdict.value
        d["summary"] = self.summary
        return json_safe(d)


def unpowered_problem(problem: Problem, options: SolveOptions) -> Scenario:
    """The same poses and mesh with every spring held at ~0 (UNPOWERED_CTRL): free flight,
    Hermite-Simpson on the MuJoCo backend with exact-Hessian steps, no resolution bounds."""
    nu = len(problem.ctrl_lower)
    p = dataclasses.replace(
        problem,
        name=f"{problem.name} (unpowered)",
        ctrl_lower=(0.0,) * nu,
        ctrl_upper=(UNPOWERED_CTRL,) * nu,
        max_stiffness_omega_h=None,
        max_angle_step=None,
    )
    o = dataclasses.replace(
        options,
        transcription="hermite_simpson",
        backend="mujoco",
        hessian="exact",
        ctrl_guess=(0.0,) * nu,
        ipopt=(),
        lower_bound="off",  # the reference itself: no comparison with itself (nlp/needed.py)
        ctrl_rate_weight=0.0,
    )
    return Scenario(p, o)


def unpowered_reference(
    sol: Solution, thresholds: Thresholds | None = None, validation: Validation | None = None
) -> Reference | None:
    """Solve and replay the unpowered flight between sol's poses; None for a model that is not
    a planar chain, and for a motion with contact phases (it starts and ends on the floor at
    rest: a flight with a free launch velocity is not its reference). A converged plan with
    every control exactly 0 (the default mode's answer where the controls are not needed,
    nlp/needed.py and nlp/lower_bound.py) is that flight itself: no solve, its own replay
    (validation, when given, else validated here)."""
    from ..nlp.solve import solve

    if not sol.model.is_planar_chain or sol.problem.contact is not None:
        return None
    if sol.success and not np.any(sol.trajectory.ctrl):
        v = validation if validation is not None else validate(sol, thresholds=thresholds)
        return Reference(
            sol.status,
            0,
            sol.objective,
            0.0,
            verdict=v.verdict,
            max_base_deviation_m=v.max_base_deviation_m,
            max_angle_deviation_deg=v.max_angle_deviation_deg,
            takeoff_qvel=tuple(float(x) for x in sol.trajectory.qvel[0]),
            plan_objective=sol.problem.objective,
            is_the_plan=True,
        )
    ref = solve(unpowered_problem(sol.problem, sol.options))
    out = Reference(
        ref.status,
        ref.iterations,
        ref.objective,
        ref.solve_seconds,
        plan_objective=sol.problem.objective,
    )
    if not out.exists:
        return out
    v = validate(ref, thresholds=thresholds)
    return dataclasses.replace(
        out,
        verdict=v.verdict,
        max_base_deviation_m=v.max_base_deviation_m,
        max_angle_deviation_deg=v.max_angle_deviation_deg,
        takeoff_qvel=tuple(float(x) for x in ref.trajectory.qvel[0]),
    )
