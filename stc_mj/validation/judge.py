"""The judge's own error: every replay comes with an estimate of its integration error.

The replay holds each control constant over a physics step (sampled at the step's midpoint, a
second-order rule) and integrates with RK4 (fourth order), so its error falls at least as
dt^2. A second replay at half the step estimates it by Richardson's rule: with p = 2 the error
of the coarser replay is about 4/3 of the difference between the two. The default step is
refined (halved, at most MAX_REFINEMENTS times) until that error is at most JUDGE_SHARE of the
thresholds, so a verdict is never decided by the judge's own error; a step given by the user
is kept and its error reported. Refining also stops, with a note, when the verdict is already
decided with a margin (the error is at most JUDGE_SHARE of the distance between the deviation
and its threshold, e.g. a replay metres off a 1 cm limit), or when halving the step does not
halve the error (a chaotic replay, whose own error is then reported as what it is).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from ..solution import Solution
from .replay import Replay, Schedule, position_angle, replay, schedule

JUDGE_SHARE = 0.1  # the judge's error at most this share of the deviation thresholds
MAX_REFINEMENTS = 3  # halvings of the default step (8x the steps at most)
RICHARDSON_P2 = 4.0 / 3.0  # error of the coarse replay / difference to the half-step one


@dataclass(frozen=True)
class JudgeError:
    """Estimated integration error of the replay the verdict uses (m, deg)."""

    base_m: float
    angle_deg: float
    timestep: float  # s, the smallest physics step of the replay used
    refinements: int  # halvings of the default step made to meet JUDGE_SHARE
    share: float  # the error as a share of the thresholds (the larger of the two)
    note: str = ""  # why the error could not be brought within JUDGE_SHARE, if so

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (a non-finite number becomes None)."""
        out: dict[str, Any] = {
            "base_m": self.base_m,
            "angle_deg": self.angle_deg,
            "timestep_s": self.timestep,
            "refinements": self.refinements,
            "share_of_thresholds": self.share,
            "method": "replay at half the step, Richardson p = 2",
        }
        if self.note:
            out["note"] = self.note
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in out.items()}  # fmt: skip


@dataclass(frozen=True, eq=False)
class JudgedReplay:
    """The schedule and replay the verdict uses, with their error bar."""

    schedule: Schedule
    replay: Replay
    error: JudgeError


def _difference(sol: Solution, coarse: Replay, fine: Replay) -> tuple[float, float]:
    """Richardson error estimate of the coarse replay (m, deg) from the half-step one."""
    cs = sol.model.coordinates
    diff = coarse.simulated - fine.simulated[::2]
    with np.errstate(all="ignore"):
        base, angle = position_angle(cs, diff)
    if not (np.isfinite(base).all() and np.isfinite(angle).all()):
        return math.inf, math.inf
    return RICHARDSON_P2 * float(base.max()), RICHARDSON_P2 * float(angle.max())


FAR_OFF = 10.0  # a replay this many thresholds off the plan is not realisable, whatever the judge


def _far_off(sol: Solution, rep: Replay, limits: tuple[float, float]) -> str:
    """A note when the replay diverged or is FAR_OFF thresholds off the plan, else ""."""
    if rep.diverged:
        return "not estimated: the replay diverged"
    with np.errstate(all="ignore"):
        base, angle = position_angle(sol.model.coordinates, rep.deviation)
    worst = max(float(np.nanmax(base)) / limits[0], float(np.nanmax(angle)) / limits[1])
    if not math.isfinite(worst) or worst > FAR_OFF:
        return (
            f"not estimated: the replay is {worst:.3g} times a threshold off the plan, so the "
            "verdict does not hang on the judge's own error"
        )
    return ""


def _why_stop(
    sol: Solution,
    coarse: Replay,
    fine: Replay,
    error: tuple[float, float],
    limits: tuple[float, float],
    previous: tuple[float, float] | None,
) -> str | None:
    """Why refining further would not change the verdict (None: refine)."""
    if coarse.diverged or fine.diverged:
        return "the replay diverged"
    if not all(math.isfinite(e) for e in error):
        return "the replay is not finite"
    base, angle = position_angle(sol.model.coordinates, coarse.deviation)
    margins = (abs(float(base.max()) - limits[0]), abs(float(angle.max()) - limits[1]))
    if all(e <= JUDGE_SHARE * mg for e, mg in zip(error, margins, strict=True)):
        return "the verdict is decided: the deviation is far from its threshold"
    falls = [e / max(p, 1e-300) for e, p in zip(error, previous or error, strict=True)]
    if previous is not None and max(falls) > 0.5:
        return "halving the step did not halve the error: a chaotic replay"
    return None


def judged_replay(
    sol: Solution,
    model: mujoco.MjModel,
    *,
    timestep: float | None,
    omega: np.ndarray,
    integrator: str,
    max_base_m: float,
    max_angle_deg: float,
) -> JudgedReplay:
    """The open-loop replay with its error bar; the default step refined until the error is at
    most JUDGE_SHARE of the thresholds (max_base_m, max_angle_deg)."""
    sch = schedule(sol, model, timestep, omega, integrator)
    rep = replay(sol, sch=sch)
    uniform = False  # every interval at the stiffest step (after the retry below)
    if rep.diverged and len(np.unique(sch.steps)) > 1:
        # Each interval's step resolves its own springs where the plan goes; a replay that
        # left the plan far enough to blow up is tried again at the stiffest interval's step
        # throughout, so that "diverged" describes the motion, not a coarse interval.
        even = schedule(sol, model, timestep, omega, integrator, uniform=True)
        rep_even = replay(sol, sch=even)
        if not rep_even.diverged:
            sch, rep, uniform = even, rep_even, True
    far = _far_off(sol, rep, (max_base_m, max_angle_deg))
    if far:  # the verdict cannot hang on the judge: say so, spend no finer replay on it
        return JudgedReplay(
            sch, rep, JudgeError(math.nan, math.nan, sch.timestep, 0, math.nan, far)
        )
    previous: tuple[float, float] | None = None
    for k in range(MAX_REFINEMENTS + 1):
        try:  # every interval's physics step halved
            half = schedule(
                sol, model, timestep, omega, integrator, refine=2 ** (k + 1), uniform=uniform
            )
        except ValueError as exc:  # too many physics steps for a finer replay
            err = JudgeError(math.nan, math.nan, sch.timestep, k, math.nan, str(exc))
            return JudgedReplay(sch, rep, err)
        fine = replay(sol, sch=half)
        base, angle = _difference(sol, rep, fine)
        share = max(base / max_base_m, angle / max_angle_deg)
        if share <= JUDGE_SHARE:
            return JudgedReplay(sch, rep, JudgeError(base, angle, sch.timestep, k, share))
        if timestep is not None:
            why: str | None = "the step was given"
        else:
            why = _why_stop(sol, rep, fine, (base, angle), (max_base_m, max_angle_deg), previous)
        if why is None and k == MAX_REFINEMENTS:
            why = f"after {MAX_REFINEMENTS} halvings"
        if why is not None:
            note = f"the judge's error exceeds {JUDGE_SHARE:g} of the thresholds ({why})"
            return JudgedReplay(sch, rep, JudgeError(base, angle, sch.timestep, k, share, note))
        previous = (base, angle)
        sch, rep = half, fine
    raise AssertionError("unreachable")  # pragma: no cover
