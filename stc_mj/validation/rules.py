"""The verdict as one rule table over what the named checks measured.

`Evidence` holds the measurements (the open-loop replay, the per-interval replays, the
resolution check, the replayed controls); `RULES` says, in order, which facts make which verdict
and what each says in words. The first rule with a verdict that applies decides it (none:
realisable); every rule that applies adds its reasons, in table order.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..nlp.ipopt import FEASIBILITY_TOL
from ..outcome import Status, Verdict
from ..units import amount
from .checks import Resolution
from .limits import LimitMet
from .replay import IntervalErrors, Replay


@dataclass(frozen=True, eq=False)
class Evidence:
    """What the checks measured; deviations in m (position) and deg (angles)."""

    replay: Replay
    intervals: IntervalErrors
    resolution: Resolution
    global_base_m: float  # largest position deviation of the whole replay
    global_angle_deg: float  # largest angle deviation of the whole replay
    local_base_m: float  # largest error of one interval alone
    local_angle_deg: float
    local_base_interval: int
    local_angle_interval: int
    amplification: float  # global over local error, both normalised by their thresholds
    position_word: str  # "base" (a planar chain's base point) or "position"
    ctrl_lower: np.ndarray  # (nu,) the problem's lower control bounds
    is_spring: np.ndarray  # (nu,) bool: the control is a spring's stiffness
    status: Status = Status.CONVERGED  # the plan's solver outcome
    violation: float = 0.0  # the plan's largest constraint violation, the constraint's units
    worst_constraint: str = ""
    violation_unit: str = ""  # the worst constraint's unit
    judge_base_m: float = 0.0  # the replay's own integration error (judge.py), m
    judge_angle_deg: float = 0.0  # and deg
    judge_estimated: bool = True  # False: not estimated (a replay far off the plan, diverged)
    limits: tuple[LimitMet, ...] = ()  # the joint limits the replay meets (limits.py)
    on_bounds: tuple[str, ...] = ()  # the plan's controls on a bound at more than a few points


@dataclass(frozen=True)
class Limits:
    """The thresholds the rules compare with (see verdict.Thresholds)."""

    base_m: float
    angle_deg: float
    interval_base_m: float
    interval_angle_deg: float


def globally_ok(e: Evidence, t: Limits) -> bool:
    """The whole replay stays within the limits."""
    return e.global_base_m <= t.base_m and e.global_angle_deg <= t.angle_deg


def locally_ok(e: Evidence, t: Limits) -> bool:
    """Every interval alone stays within the per-interval limits (the plan obeys the dynamics
    locally)."""
    return (
        e.local_base_m <= t.interval_base_m
        and e.local_angle_deg <= t.interval_angle_deg
        and not e.intervals.diverged
    )


def infeasible_plan(e: Evidence, t: Limits) -> bool:
    """The plan violates its own constraints beyond the solver's tolerance (infeasible or
    failed): whatever MuJoCo does with it, it is not a solution of the problem."""
    return e.status in (Status.INFEASIBLE, Status.FAILED)


def _amount(e: Evidence) -> str:
    return amount(e.violation, e.violation_unit)


def _plan_status(e: Evidence, t: Limits) -> list[str]:
    if infeasible_plan(e, t):
        return [
            f"the plan is not a solution: the solve ended {e.status.value} with a constraint "
            f"violated by {_amount(e)} ({e.worst_constraint}); the replay below judges "
            "that point, not a motion that meets the problem"
        ]
    feasible = "feasible, " if e.violation <= FEASIBILITY_TOL else ""
    return [
        f"the plan is {e.status.value} ({feasible}max violation {_amount(e)} in "
        f"{e.worst_constraint}; not converged to the requested tolerance)"
    ]


def _diverged(e: Evidence, t: Limits) -> list[str]:
    return [f"the replay diverged: {e.replay.divergence}"]


def _deviation(e: Evidence, t: Limits) -> list[str]:
    return [
        f"open-loop replay deviates by at most {e.global_base_m:.3g} m ({e.position_word}) and "
        f"{e.global_angle_deg:.3g} deg (limits {t.base_m:g} m, {t.angle_deg:g} deg; "
        + (
            f"the judge's own integration error {e.judge_base_m:.2g} m / "
            f"{e.judge_angle_deg:.2g} deg)"
            if e.judge_estimated
            else "far off the plan: the judge's own error not estimated)"
        )
    ]


def _inconsistent(e: Evidence, t: Limits) -> list[str]:
    return [
        f"locally inconsistent: one interval alone drifts by {e.local_base_m:.3g} m (interval "
        f"{e.local_base_interval}) / {e.local_angle_deg:.3g} deg (interval "
        f"{e.local_angle_interval}): the mesh does not represent the dynamics there"
    ]


def _amplified(e: Evidence, t: Limits) -> list[str]:
    return [
        f"locally consistent (at most {e.local_base_m:.3g} m / {e.local_angle_deg:.3g} deg per "
        f"interval), but the flight amplifies errors {e.amplification:.3g}x"
    ]


def _unresolved(e: Evidence, t: Limits) -> list[str]:
    return e.resolution.unresolved()


def _below_bound(e: Evidence, t: Limits) -> list[str]:
    out = []
    low = e.replay.ctrl.min(axis=0) if e.replay.ctrl.size else np.zeros(0)
    lower = e.ctrl_lower
    # Within the solver's feasibility tolerance a bound is met (a spring at -3.5e-9 N.m/rad is
    # IPOPT's rounding, not a negative spring).
    slack = np.maximum(FEASIBILITY_TOL, 1e-9 * np.abs(lower))
    for j in np.flatnonzero(low < lower - slack):
        negative = bool(e.is_spring[j]) and low[j] < -FEASIBILITY_TOL
        out.append(
            f"between points the transcription's interpolant takes "
            f"{e.resolution.actuator_names[j]} to {low[j]:.4g}, below its lower bound "
            f"{lower[j]:g}" + (": a negative spring is unstable" if negative else "")
        )
    return out


def _limits(e: Evidence, t: Limits) -> list[str]:
    return [hit.text() for hit in e.limits]


def _on_bounds(e: Evidence, t: Limits) -> list[str]:
    return list(e.on_bounds)


@dataclass(frozen=True)
class Rule:
    """When `applies`, the rule implies `verdict` (None: it only explains) and says `reasons`."""

    name: str
    applies: Callable[[Evidence, Limits], bool]
    verdict: Verdict | None
    reasons: Callable[[Evidence, Limits], list[str]]


RULES: tuple[Rule, ...] = (
    Rule(
        "plan not converged",
        lambda e, t: e.status is not Status.CONVERGED,
        None,
        _plan_status,
    ),
    Rule("diverged", lambda e, t: e.replay.diverged, Verdict.DIVERGED, _diverged),
    Rule("deviation", lambda e, t: not e.replay.diverged, None, _deviation),
    Rule(
        "locally inconsistent",
        lambda e, t: not e.replay.diverged and not locally_ok(e, t),
        Verdict.NOT_REALISABLE,
        _inconsistent,
    ),
    Rule(
        "amplified",
        lambda e, t: not e.replay.diverged and locally_ok(e, t) and not globally_ok(e, t),
        Verdict.NOT_REALISABLE,
        _amplified,
    ),
    Rule("joint limits met", lambda e, t: bool(e.limits), None, _limits),
    Rule("infeasible plan", infeasible_plan, Verdict.NOT_REALISABLE, lambda e, t: []),
    Rule("unresolved springs", lambda e, t: True, None, _unresolved),
    Rule("controls below their bounds", lambda e, t: True, None, _below_bound),
    Rule("controls on their bounds", lambda e, t: bool(e.on_bounds), None, _on_bounds),
)


def judge(e: Evidence, t: Limits) -> tuple[Verdict, list[str]]:
    """(verdict, reasons) by the rule table."""
    verdict: Verdict | None = None
    reasons: list[str] = []
    for rule in RULES:
        if not rule.applies(e, t):
            continue
        if verdict is None and rule.verdict is not None:
            verdict = rule.verdict
        reasons.extend(rule.reasons(e, t))
    return (verdict or Verdict.REALISABLE), reasons


# Below this share of its limit the global error is round-off (an exactly unpowered flight
# replays to 1e-10 m / 6e-6 deg against 0.01 m / 1 deg): a ratio of two such numbers (152x,
# measured) says nothing about the flight, so the amplification is not given.
AMPLIFICATION_FLOOR = 1e-5


def amplification(e_global: tuple[float, float], e_local: tuple[float, float], t: Limits) -> float:
    """Global over local error, each the larger of position / its limit and angle / its limit;
    NaN when either is not finite, the local error is 0 or the global one is below
    AMPLIFICATION_FLOOR of its limit."""
    g = max(e_global[0] / t.base_m, e_global[1] / t.angle_deg)
    loc = max(e_local[0] / t.interval_base_m, e_local[1] / t.interval_angle_deg)
    if math.isfinite(g) and math.isfinite(loc) and loc > 0 and g >= AMPLIFICATION_FLOOR:
        return g / loc
    return math.nan
