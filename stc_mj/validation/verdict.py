"""Is the solved motion physically realisable? Replay, local errors, invariants, resolution.

Verdicts:
  realisable      the open-loop MuJoCo replay of the stiffness schedule stays within the
                  thresholds over the whole flight, and every single interval does too;
  not_realisable  it does not; the reasons say why (unresolved springs, local inconsistency,
                  amplification of small local errors by a sensitive flight);
  diverged        the simulation produced NaN/inf or MuJoCo reset it as unstable.
When the open-loop verdict is not "realisable" but every interval alone is within the
thresholds (the plan obeys the dynamics locally), a replay with time-varying LQR feedback
(`feedback.py`) says whether small corrections keep MuJoCo on the plan: a motion through an
unstable pose is never reproduced open loop, yet may be sound ("realisable with feedback" in
the reasons and validation.json's "feedback"; the verdict itself stays the open-loop one).
Deviations are in thesis units: the base point's distance in metres, absolute angles in degrees.
Errors are normalised by the thresholds (base / max_base, angle / max_angle, the larger of the
two) to define the amplification factor: global normalised error / largest local one.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..outcome import Verdict
from ..solution import Solution
from ..units import Coordinates
from .checks import Invariants, Resolution, invariants, invariants_apply, resolution
from .contact_judge import ContactJudgement, as_replay, interval_errors, judge_contact
from .contact_verdict import ContactLimits, contact_verdict
from .feedback import Tracking, track
from .judge import JudgeError, judged_replay
from .limits import LimitMet, limits_met
from .replay import (
    IntervalErrors,
    Replay,
    Schedule,
    interval_replay,
    position_angle,
    replay_steps,
    spring_omega,
)
from .rules import Evidence, Limits, amplification, judge, locally_ok

VERDICTS = tuple(v.value for v in Verdict)
MAX_INVARIANT_SAMPLES = 4000  # replay states used for the replay's own invariant drifts


@dataclass(frozen=True)
class Thresholds:
    """Limits of the verdict; defaults 1 cm / 1 deg over the flight and over any one interval."""

    max_base_deviation_m: float = 0.01
    max_angle_deviation_deg: float = 1.0
    max_interval_base_error_m: float = 0.01
    max_interval_angle_error_deg: float = 1.0
    max_omega_h: float = 1.0  # a spring with omega * h above this is not resolved by the mesh
    # motions with contact phases (contact_judge.py):
    max_penetration_m: float = 0.002  # how deep a contact site may sink into the floor
    max_slip_m: float = 0.002  # how far a site may slide during one stance
    max_contact_force_error: float = 0.1  # RMS floor-force error over the mesh intervals / m g

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            x = getattr(self, f.name)
            if not (isinstance(x, (int, float)) and math.isfinite(x) and x > 0):
                raise ValueError(f"threshold {f.name} must be a finite number > 0 (got {x!r})")

    def limits(self) -> Limits:
        """The limits the rule table compares with."""
        return Limits(
            self.max_base_deviation_m,
            self.max_angle_deviation_deg,
            self.max_interval_base_error_m,
            self.max_interval_angle_error_deg,
        )


# The thresholds' one registry: field -> (command-line flag, metavar, help). The CLI's verdict
# flags are made from it, and their defaults are the dataclass's.
THRESHOLD_FLAGS = {
    "max_base_deviation_m": (
        "--max-base-deviation",
        "M",
        "largest base-point (position) deviation over the motion, m",
    ),
    "max_angle_deviation_deg": (
        "--max-angle-deviation",
        "DEG",
        "largest absolute-angle deviation over the motion, deg",
    ),
    "max_interval_base_error_m": (
        "--max-interval-base-error",
        "M",
        "largest position error of one interval replayed alone, m",
    ),
    "max_interval_angle_error_deg": (
        "--max-interval-angle-error",
        "DEG",
        "largest angle error of one interval replayed alone, deg",
    ),
    "max_omega_h": (
        "--max-omega-h",
        "W",
        "spring natural frequency x step above which it is unresolved (rad)",
    ),
    "max_penetration_m": (
        "--max-penetration",
        "M",
        "contact: deepest a site may sink into the floor in the replay, m",
    ),
    "max_slip_m": ("--max-slip", "M", "contact: farthest a site may slide in one stance, m"),
    "max_contact_force_error": (
        "--max-contact-force-error",
        "SHARE",
        "contact: RMS error of MuJoCo's floor force against the plan's, share of the weight",
    ),
}


@dataclass(frozen=True, eq=False)
class Validation:
    """MuJoCo's judgement of a Solution: the verdict, its reasons, and every measurement behind
    them (deviations in m and deg; see the module docstring)."""

    verdict: Verdict
    reasons: tuple[str, ...]
    thresholds: Thresholds
    replay: Replay
    intervals: IntervalErrors
    invariants: Invariants  # along the optimised trajectory
    replay_invariants: Invariants  # along the simulation (a check of the simulator itself)
    resolution: Resolution
    max_base_deviation_m: float
    max_angle_deviation_deg: float
    max_abs_deviation: dict  # per thesis coordinate
    rms_deviation: dict
    final_pose_error: dict
    max_interval_error: dict
    amplification: float
    coordinates: Coordinates  # of the deviations (the model's: thesis coordinates for the lamp)
    stiffness_controls: bool = True  # Model.controls_are_stiffness: labels the figures
    ctrl_units: tuple[str, ...] = ()  # Model.ctrl_units: what one unit of each control is
    feedback: Tracking | None = None  # the replay with LQR feedback (when not realisable)
    judge_error: JudgeError | None = None  # the replay's own integration error (judge.py)
    contact: ContactJudgement | None = None  # motions with contact phases: replay is the
    # stabilised replay with MuJoCo's contacts on (contact_judge.py)
    invariants_why: str = ""  # why the free-flight invariants do not hold ('' when they do)
    limits_met: tuple[LimitMet, ...] = ()  # joint limits the replay meets (limits.py)

    @property
    def invariants_apply(self) -> bool:
        """The free-flight invariants hold for this motion (invariants_why is '')."""
        return not self.invariants_why

    def __repr__(self) -> str:
        return (
            f"Validation({self.verdict.value}: replay {self.replay.integrator} dt "
            f"{replay_steps(self.replay, '.3g')} s, max position "
            f"{self.max_base_deviation_m:.3g} m, max angle {self.max_angle_deviation_deg:.3g} "
            "deg, amplification "
            f"{self.amplification:.3g}x; {len(self.reasons)} reason(s))".replace("nanx", "n/a")
        )

    def to_dict(self) -> dict:
        """JSON-ready; a non-finite number (a diverged replay) becomes None."""
        return json_safe(
            {
                "verdict": self.verdict.value,
                "reasons": list(self.reasons),
                "thresholds": dataclasses.asdict(self.thresholds),
                "integrator": self.replay.integrator,
                "timestep_s": self.replay.timestep,  # the smallest physics step
                "max_timestep_s": self.replay.max_timestep or self.replay.timestep,
                "max_base_deviation_m": self.max_base_deviation_m,
                "max_angle_deviation_deg": self.max_angle_deviation_deg,
                "max_abs_deviation": self.max_abs_deviation,
                "rms_deviation": self.rms_deviation,
                "final_pose_error": self.final_pose_error,
                "max_interval_error": self.max_interval_error,
                "amplification": self.amplification,
                # momentum is conserved in a free flight only: with contact phases the floor's
                # impulses change it, on a fixed base the world's, outside the x-z plane the
                # in-plane numbers are not the invariants: a drift would mean nothing there
                "invariant_drift": self.invariants.drift if self.invariants_apply else None,
                "replay_invariant_drift": self.replay_invariants.drift
                if self.invariants_apply
                else None,
                "invariants_not_applicable": "" if self.invariants_apply else self.invariants_why,
                "max_omega_h": {
                    n: float(self.resolution.omega_h[:, j].max(initial=0))
                    for j, n in enumerate(self.resolution.actuator_names)
                },
                "simulator_warnings": list(self.replay.warnings),
                "divergence": self.replay.divergence,
                "feedback": None if self.feedback is None else self.feedback.to_dict(),
                "judge_error": None if self.judge_error is None else self.judge_error.to_dict(),
                "replay_kind": "open loop, contacts off"
                if self.contact is None
                else "stabilised (time-varying LQR), MuJoCo contacts on",
                "contact": None if self.contact is None else self.contact.to_dict(),
                "joint_limits_met": [hit.to_dict() for hit in self.limits_met],
            }
        )


def json_safe(x: Any) -> Any:
    """x with tuples as lists, numpy scalars as Python numbers and non-finite floats as None
    (JSON has no NaN), recursively."""
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def _finite_max(x: np.ndarray) -> float:
    return float(np.max(x)) if np.isfinite(x).all() else math.inf


@dataclass(frozen=True, eq=False)
class _Context:
    sol: Solution
    schedule: Schedule
    thresholds: Thresholds
    omega: np.ndarray  # (n, nu) spring natural frequencies at the plan's points, rad/s


def _replay_invariants(c: _Context, measured: dict[str, Any]) -> Invariants:
    rep = measured["replay"]
    stride = max(1, len(rep.t) // MAX_INVARIANT_SAMPLES)
    with np.errstate(all="ignore"):
        return invariants(
            c.sol.model.mj,
            rep.t[::stride],
            rep.simulated_qpos[::stride],
            rep.simulated_qvel[::stride],
        )


def _resolution(c: _Context, measured: dict[str, Any]) -> Resolution:
    sol = c.sol
    return resolution(
        c.omega,
        sol.trajectory.t,
        sol.options.partitions,
        sol.h,
        c.thresholds.max_omega_h,
        sol.model.actuator_names,
    )


# The named checks, run in this order; each sees what the earlier ones measured.
CHECKS: tuple[tuple[str, Callable[[_Context, dict[str, Any]], Any]], ...] = (
    ("replay", lambda c, measured: measured["judge"].replay),  # judge.py made it, error bar too
    ("intervals", lambda c, _: interval_replay(c.sol, sch=c.schedule)),
    ("resolution", _resolution),
    ("invariants", lambda c, _: invariants(c.sol.model.mj, *_plan(c.sol))),
    ("replay_invariants", _replay_invariants),
)


def _plan(sol: Solution) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    tr = sol.trajectory
    return tr.t, tr.qpos, tr.qvel


def _evidence(c: _Context, measured: dict[str, Any]) -> Evidence:
    """The rule table's inputs from the checks' measurements."""
    sol, th = c.sol, c.thresholds
    rep, loc = measured["replay"], measured["intervals"]
    cs = sol.model.coordinates
    base, angle = position_angle(cs, rep.deviation)
    g = (_finite_max(base), _finite_max(angle))
    local = (_finite_max(loc.base_m), _finite_max(loc.angle_deg))
    err = measured["judge"].error
    judge_err = (_or_zero(err.base_m), _or_zero(err.angle_deg))
    # The amplification is the motion's: the judge's own error is taken off the global error.
    motion = (max(g[0] - judge_err[0], 0.0), max(g[1] - judge_err[1], 0.0))
    return Evidence(
        replay=rep,
        intervals=loc,
        resolution=measured["resolution"],
        global_base_m=g[0],
        global_angle_deg=g[1],
        local_base_m=local[0],
        local_angle_deg=local[1],
        local_base_interval=_argmax(loc.base_m),
        local_angle_interval=_argmax(loc.angle_deg),
        amplification=amplification(motion, local, th.limits()),
        position_word="base" if sol.model.is_planar_chain else "position",
        ctrl_lower=np.array(sol.problem.ctrl_lower, float),
        is_spring=sol.model.stiffness_per_ctrl > 0,
        status=sol.status,
        violation=sol.max_constraint_violation,
        worst_constraint=sol.worst_constraint,
        violation_unit=sol.worst_constraint_unit,
        judge_base_m=judge_err[0],
        judge_angle_deg=judge_err[1],
        judge_estimated=math.isfinite(err.base_m) and math.isfinite(err.angle_deg),
        limits=_limits_met(sol, rep),
        on_bounds=on_bounds(sol),
    )


def on_bounds(sol: Solution) -> tuple[str, ...]:
    """The plan's controls on a bound at more than a few points, one line each (the verdict's
    reasons say them: a schedule on its bound is the bound's answer, not the problem's)."""
    from ..nlp.resolution import FEW_POINTS, controls_on_bounds, describe_bounds

    lines = describe_bounds(controls_on_bounds(sol), min_points=FEW_POINTS + 1)
    return tuple(f"the plan's {line}" for line in lines)


def _limits_met(sol: Solution, rep: Replay) -> tuple[LimitMet, ...]:
    if rep.planned_qpos is None:
        return ()
    return limits_met(sol.model, rep.t, rep.simulated_qpos, rep.planned_qpos)


def _or_zero(x: float) -> float:
    return x if math.isfinite(x) else 0.0


def _argmax(x: np.ndarray) -> int:
    return int(np.nanargmax(x)) if np.isfinite(x).any() else 0


def validate(
    sol: Solution,
    *,
    thresholds: Thresholds | None = None,
    timestep: float | None = None,
    integrator: str = "rk4",
) -> Validation:
    """Judge a solution by replaying it in MuJoCo: the named CHECKS measure, the rule table
    (rules.RULES) decides the verdict and says why; solves nothing (see reference.py for the
    unpowered reference). timestep: the replay's physics step (s, must divide the mesh step;
    None: chosen, see replay.py); integrator: the replay's, "rk4" (default) or "model".

    When the open-loop verdict fails although every interval alone is consistent, the replay
    with feedback (feedback.py) says whether the plan is sound but unstable."""
    th = thresholds or Thresholds()
    m, tr = sol.model.mj, sol.trajectory
    omega = spring_omega(m, tr.qpos, tr.ctrl)
    if sol.problem.contact is not None:
        return _validate_contact(sol, th, omega)
    judged = judged_replay(
        sol,
        m,
        timestep=timestep,
        omega=omega,
        integrator=integrator,
        max_base_m=th.max_base_deviation_m,
        max_angle_deg=th.max_angle_deviation_deg,
    )
    c = _Context(sol, judged.schedule, th, omega)
    measured: dict[str, Any] = {"judge": judged}
    for name, check in CHECKS:
        measured[name] = check(c, measured)
    evidence = _evidence(c, measured)
    verdict, reasons = judge(evidence, th.limits())
    tracking = None
    # Feedback answers "sound but unstable?"; a plan that one interval alone cannot reproduce
    # does not obey the dynamics, and correcting it would only make another motion.
    if verdict is not Verdict.REALISABLE and locally_ok(evidence, th.limits()):
        tracking = track(sol, c.schedule, th)
        reasons.append(tracking.summary())
    return _validation(c, measured, evidence, verdict, reasons, tracking)


def _validate_contact(sol: Solution, th: Thresholds, omega: np.ndarray) -> Validation:
    """A motion with contact phases: judged by its stabilised replay with contacts on."""
    j = judge_contact(
        sol,
        th.max_base_deviation_m,
        th.max_angle_deviation_deg,
        th.max_slip_m,
        th.max_penetration_m,
    )
    limits = ContactLimits(
        th.max_base_deviation_m,
        th.max_angle_deviation_deg,
        th.max_penetration_m,
        th.max_slip_m,
        th.max_contact_force_error,
    )
    verdict, reasons = contact_verdict(sol, j, limits)
    reasons = [*reasons, *on_bounds(sol)]
    rep = as_replay(sol, j, j.stabilised)
    loc = interval_errors(sol, j)
    steps = np.full(sol.options.partitions, int(j.settings["steps_per_interval"]))
    c = _Context(sol, Schedule(rep.timestep, steps, rep.t, rep.ctrl, j.reference.qpos), th, omega)
    cs = sol.model.coordinates
    base, angle = position_angle(cs, rep.deviation)
    measured: dict[str, Any] = {"replay": rep, "intervals": loc}
    for name, check in CHECKS:  # the contact-free checks of the plan and of this replay
        if name not in measured:
            measured[name] = check(c, measured)
    evidence = Evidence(
        replay=rep,
        intervals=loc,
        resolution=measured["resolution"],
        global_base_m=_finite_max(base),
        global_angle_deg=_finite_max(angle),
        local_base_m=_finite_max(loc.base_m),
        local_angle_deg=_finite_max(loc.angle_deg),
        local_base_interval=_argmax(loc.base_m),
        local_angle_interval=_argmax(loc.angle_deg),
        amplification=math.nan,
        position_word="position",
        ctrl_lower=np.array(sol.problem.ctrl_lower, float),
        is_spring=sol.model.stiffness_per_ctrl > 0,
        status=sol.status,
        violation=sol.max_constraint_violation,
        worst_constraint=sol.worst_constraint,
        violation_unit=sol.worst_constraint_unit,
        judge_base_m=0.0,
        judge_angle_deg=0.0,
        judge_estimated=False,
        limits=_limits_met(sol, rep),
        on_bounds=on_bounds(sol),
    )
    out = _validation(c, measured, evidence, verdict, reasons, None)
    floor = "contact phases: the floor's impulses change the momentum"
    return dataclasses.replace(out, contact=j, judge_error=None, invariants_why=floor)


def _validation(
    c: _Context,
    measured: dict[str, Any],
    e: Evidence,
    verdict: Verdict,
    reasons: list[str],
    tracking: Tracking | None,
) -> Validation:
    sol = c.sol
    cs = sol.model.coordinates
    dev = e.replay.deviation
    final_err = cs.from_qpos(e.replay.simulated_qpos[-1]) - cs.from_qpos(
        np.array(sol.problem.final_qpos)
    )
    with np.errstate(all="ignore"):
        rms = {n: float(np.sqrt(np.mean(dev[:, k] ** 2))) for k, n in enumerate(cs.names)}
    starts = sol.layout.nodes  # interval i starts at nodes()[i] (unequal steps too)
    local = {
        "base_m": e.local_base_m,
        "base_interval": e.local_base_interval,
        "base_t_s": float(starts[e.local_base_interval]),
        "angle_deg": e.local_angle_deg,
        "angle_interval": e.local_angle_interval,
        "angle_t_s": float(starts[e.local_angle_interval]),
    }
    return Validation(
        verdict=verdict,
        reasons=tuple(reasons),
        thresholds=c.thresholds,
        replay=e.replay,
        intervals=e.intervals,
        invariants=measured["invariants"],
        replay_invariants=measured["replay_invariants"],
        resolution=e.resolution,
        max_base_deviation_m=e.global_base_m,
        max_angle_deviation_deg=e.global_angle_deg,
        max_abs_deviation={n: _finite_max(np.abs(dev[:, k])) for k, n in enumerate(cs.names)},
        rms_deviation=rms,
        final_pose_error={n: float(final_err[k]) for k, n in enumerate(cs.names)},
        max_interval_error=local,
        amplification=float(e.amplification),
        coordinates=cs,
        stiffness_controls=sol.model.controls_are_stiffness,
        ctrl_units=sol.model.ctrl_units,
        feedback=tracking,
        judge_error=measured["judge"].error if "judge" in measured else None,
        invariants_why=invariants_apply(sol.model.mj),
        limits_met=e.limits,
    )
