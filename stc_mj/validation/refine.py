"""Mesh convergence: does the answer stay when the mesh is refined?

`refine_check` solves the same problem again at twice the partitions, warm-started from the
answer, and compares the two at the coarse plan's points (all of them points of the fine mesh
too): the control schedule (RMS over those points and maximum of the difference, relative to
the schedules' range) and the motion (largest difference of each coordinate, m and deg). A
schedule that belongs to the problem changes little; one decided by the mesh (a saw-tooth
between nodes and midpoints, a bound that moves with the step) changes by its whole range.

A solve of its own, like the unpowered reference: run by the CLI (`solve --refine-check`),
never inside `validate`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..options import MAX_PARTITIONS
from ..outcome import Status
from ..solution import Solution
from .verdict import json_safe

# The schedule is called mesh-converged when the difference is within these shares of its
# range (the targets issue 15 set: 2% RMS, 5% max).
CONVERGED_RMS = 0.02
CONVERGED_MAX = 0.05


@dataclass(frozen=True)
class RefineCheck:
    """The answer at N partitions against the same problem at factor x N.

    schedule_rms / schedule_max: over the coarse plan's points, |u_fine - u_coarse| by the
    larger range of the two schedules (0 when both are constant and equal), the worst control
    (worst_control). max_position_m / max_angle_deg: the largest coordinate differences.
    """

    partitions: tuple[int, int]
    status: Status  # of the finer solve
    iterations: int
    objective: tuple[float, float]
    schedule_rms: float
    schedule_max: float
    worst_control: str
    max_position_m: float
    max_angle_deg: float

    @property
    def converged(self) -> bool:
        """The finer solve converged and the schedule moved by at most CONVERGED_RMS (RMS) and
        CONVERGED_MAX (max) of its range."""
        return (
            self.status is Status.CONVERGED
            and self.schedule_rms <= CONVERGED_RMS
            and self.schedule_max <= CONVERGED_MAX
        )

    @property
    def summary(self) -> str:
        """One sentence for the command line and the reasons."""
        n, fine = self.partitions
        if self.status is not Status.CONVERGED:
            return f"refined to {fine} partitions: the finer solve is {self.status.value}"
        word = "mesh-converged" if self.converged else "NOT mesh-converged"
        return (
            f"refined from {n} to {fine} partitions: schedule {word} (difference "
            f"{100 * self.schedule_rms:.3g}% RMS, {100 * self.schedule_max:.3g}% max of its range"
            f", {self.worst_control}); motion within {self.max_position_m:.3g} m / "
            f"{self.max_angle_deg:.3g} deg; objective {self.objective[0]:.6g} -> "
            f"{self.objective[1]:.6g}"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready, with the summary sentence."""
        d = dataclasses.asdict(self)
        d["status"] = self.status.value
        d["converged"] = self.converged
        d["summary"] = self.summary
        return json_safe(d)


def schedule_difference(coarse: Solution, fine: Solution) -> tuple[float, float, str]:
    """(RMS, max, actuator) of fine's controls minus coarse's at coarse's points, over the
    larger range of the two schedules; the worst actuator by RMS."""
    from ..testing.paths import timed_path  # testing builds on validation: imported on use

    times = np.asarray(coarse.trajectory.t, float)
    _, u_fine = timed_path(fine).sample(times)
    u = np.asarray(coarse.trajectory.ctrl, float)
    assert u_fine is not None
    d = u_fine - u
    span = np.maximum(np.ptp(u, axis=0), np.ptp(u_fine, axis=0))
    rms, big = np.sqrt((d**2).mean(axis=0)), np.abs(d).max(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        rel_rms = np.where(span > 0, rms / span, np.where(rms > 0, math.inf, 0.0))
        rel_max = np.where(span > 0, big / span, np.where(big > 0, math.inf, 0.0))
    if rel_rms.size == 0:
        return 0.0, 0.0, ""
    j = int(np.argmax(rel_rms))
    return float(rel_rms[j]), float(rel_max.max()), coarse.model.actuator_names[j]


def check_refinable(partitions: int, factor: int = 2) -> None:
    """Refuse, before any solve, a mesh whose refinement exceeds MAX_PARTITIONS."""
    if partitions * factor > MAX_PARTITIONS:
        raise ValueError(
            f"--refine-check: {partitions} partitions refined {factor}x is "
            f"{partitions * factor}, above the maximum {MAX_PARTITIONS}"
        )


def refine_check(sol: Solution, *, factor: int = 2) -> RefineCheck:
    """Solve sol's problem at factor x its partitions, warm-started from sol, and compare."""
    from ..nlp.solve import solve
    from ..testing.paths import compare_paths

    n = sol.options.partitions
    check_refinable(n, factor)
    fine = solve(sol.problem, dataclasses.replace(sol.options, partitions=factor * n), warm=sol)
    if fine.status is not Status.CONVERGED:
        nan = math.nan
        return RefineCheck(
            (n, factor * n), fine.status, fine.iterations, (sol.objective, fine.objective),
            nan, nan, "", nan, nan,
        )  # fmt: skip
    rms, big, worst = schedule_difference(sol, fine)
    paths = compare_paths(sol, fine)
    pos = paths.largest("m")
    ang = paths.largest("deg")
    return RefineCheck(
        partitions=(n, factor * n),
        status=fine.status,
        iterations=fine.iterations,
        objective=(sol.objective, fine.objective),
        schedule_rms=rms,
        schedule_max=big,
        worst_control=worst,
        max_position_m=0.0 if pos is None else float(abs(pos.difference)),
        max_angle_deg=0.0 if ang is None else float(abs(ang.difference)),
    )
