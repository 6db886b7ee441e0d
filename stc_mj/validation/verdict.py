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
from dataclasses import dataclass

import numpy as np

from ..model import actuator_names, controls_are_stiffness, load_model, stiffness_per_ctrl
from ..problem import Problem
from ..solution import Solution
from ..units import coordinates
from .checks import Invariants, Resolution, invariants, resolution
from .feedback import Tracking, track
from .replay import (
    IntervalErrors,
    Replay,
    interval_replay,
    position_angle,
    replay,
    schedule,
    spring_omega,
)

VERDICTS = ("realisable", "not_realisable", "diverged")
MAX_INVARIANT_SAMPLES = 4000  # replay states used for the replay's own invariant drifts


@dataclass(frozen=True)
class Thresholds:
    """Limits of the verdict; defaults 1 cm / 1 deg over the flight and over any one interval."""

    max_base_deviation_m: float = 0.01
    max_angle_deviation_deg: float = 1.0
    max_interval_base_error_m: float = 0.01
    max_interval_angle_error_deg: float = 1.0
    max_omega_h: float = 1.0  # a spring with omega * h above this is not resolved by the mesh

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            x = getattr(self, f.name)
            if not (isinstance(x, (int, float)) and math.isfinite(x) and x > 0):
                raise ValueError(f"threshold {f.name} must be a finite number > 0 (got {x!r})")


@dataclass(frozen=True, eq=False)
class Validation:
    verdict: str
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
    reference: dict | None = None
    coordinates: object = None  # units.Coordinates of the deviations (None: the lamp's)
    stiffness_controls: bool = True  # model.controls_are_stiffness: labels the figures
    feedback: Tracking | None = None  # the replay with LQR feedback (when not realisable)

    def to_dict(self) -> dict:
        """JSON-ready; a non-finite number (a diverged replay) becomes None."""
        return _json_safe(
            {
                "verdict": self.verdict,
                "reasons": list(self.reasons),
                "thresholds": dataclasses.asdict(self.thresholds),
                "integrator": self.replay.integrator,
                "timestep_s": self.replay.timestep,
                "max_base_deviation_m": self.max_base_deviation_m,
                "max_angle_deviation_deg": self.max_angle_deviation_deg,
                "max_abs_deviation": self.max_abs_deviation,
                "rms_deviation": self.rms_deviation,
                "final_pose_error": self.final_pose_error,
                "max_interval_error": self.max_interval_error,
                "amplification": self.amplification,
                "invariant_drift": self.invariants.drift,
                "replay_invariant_drift": self.replay_invariants.drift,
                "max_omega_h": {
                    n: float(self.resolution.omega_h[:, j].max(initial=0))
                    for j, n in enumerate(self.resolution.actuator_names)
                },
                "simulator_warnings": list(self.replay.warnings),
                "feedback": None if self.feedback is None else self.feedback.to_dict(),
                "unpowered_reference": self.reference,
            }
        )


def _json_safe(x):
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def _finite_max(x: np.ndarray) -> float:
    return float(np.max(x)) if np.isfinite(x).all() else math.inf


def validate(
    sol: Solution,
    *,
    thresholds: Thresholds | None = None,
    timestep: float | None = None,
    reference: bool = False,
    integrator: str = "rk4",
) -> Validation:
    """Judge a solution; reference=True also solves and replays the unpowered flight;
    integrator: the replay's, "rk4" (default) or "model" (see replay.py)."""
    th = thresholds or Thresholds()
    m = load_model(sol.problem.model_path)
    tr = sol.trajectory
    omega = spring_omega(m, tr.qpos, tr.ctrl)
    sch = schedule(sol, m, timestep, omega, integrator)
    rep = replay(sol, sch=sch)
    loc = interval_replay(sol, sch=sch)
    dev = rep.deviation
    cs = coordinates(m)
    coords = cs.names
    base, angle = position_angle(cs, dev)
    g_base, g_angle = _finite_max(base), _finite_max(angle)
    final_err = cs.from_qpos(rep.simulated_qpos[-1]) - cs.from_qpos(
        np.array(sol.problem.final_qpos)
    )

    i_base = int(np.nanargmax(loc.base_m)) if np.isfinite(loc.base_m).any() else 0
    i_angle = int(np.nanargmax(loc.angle_deg)) if np.isfinite(loc.angle_deg).any() else 0
    l_base, l_angle = _finite_max(loc.base_m), _finite_max(loc.angle_deg)
    h = sol.problem.h
    local = {
        "base_m": l_base,
        "base_interval": i_base,
        "base_t_s": i_base * h,
        "angle_deg": l_angle,
        "angle_interval": i_angle,
        "angle_t_s": i_angle * h,
    }

    res = resolution(omega, tr.t, sol.problem.partitions, h, th.max_omega_h, actuator_names(m))
    inv = invariants(m, tr.t, tr.qpos, tr.qvel)
    stride = max(1, len(rep.t) // MAX_INVARIANT_SAMPLES)
    with np.errstate(all="ignore"):
        rinv = invariants(
            m, rep.t[::stride], rep.simulated_qpos[::stride], rep.simulated_qvel[::stride]
        )

    g_norm = max(g_base / th.max_base_deviation_m, g_angle / th.max_angle_deviation_deg)
    l_norm = max(l_base / th.max_interval_base_error_m, l_angle / th.max_interval_angle_error_deg)
    finite = math.isfinite(g_norm) and math.isfinite(l_norm) and l_norm > 0
    amplification = g_norm / l_norm if finite else math.nan

    reasons: list[str] = []
    unresolved = res.unresolved()
    if rep.diverged:
        verdict = "diverged"
        reasons.append(f"the replay diverged: {rep.divergence}")
    else:
        globally_ok = g_base <= th.max_base_deviation_m and g_angle <= th.max_angle_deviation_deg
        locally_ok = (
            l_base <= th.max_interval_base_error_m
            and l_angle <= th.max_interval_angle_error_deg
            and not loc.diverged
        )
        verdict = "realisable" if globally_ok and locally_ok else "not_realisable"
        where = "base" if cs.kind == "thesis" else "position"
        reasons.append(
            f"open-loop replay deviates by at most {g_base:.3g} m ({where}) and {g_angle:.3g} deg "
            f"(limits {th.max_base_deviation_m:g} m, {th.max_angle_deviation_deg:g} deg)"
        )
        if not locally_ok:
            reasons.append(
                f"locally inconsistent: one interval alone drifts by {l_base:.3g} m (interval "
                f"{i_base}) / {l_angle:.3g} deg (interval {i_angle}): the mesh does not "
                "represent the dynamics there"
            )
        elif not globally_ok:
            reasons.append(
                f"locally consistent (at most {l_base:.3g} m / {l_angle:.3g} deg per interval), "
                f"but the flight amplifies errors {amplification:.3g}x"
            )
    reasons.extend(unresolved)
    lower = np.array(sol.problem.ctrl_lower)
    spring = stiffness_per_ctrl(m) > 0
    below = rep.ctrl.min(axis=0) < lower - 1e-9 * np.maximum(1.0, np.abs(lower))
    for j in np.flatnonzero(below):
        reasons.append(
            f"between points the transcription's interpolant takes {res.actuator_names[j]} to "
            f"{rep.ctrl[:, j].min():.4g}, below its lower bound {lower[j]:g}"
            + (": a negative spring is unstable" if spring[j] and rep.ctrl[:, j].min() < 0 else "")
        )
    tracking = None
    consistent = (
        not loc.diverged
        and l_base <= th.max_interval_base_error_m
        and l_angle <= th.max_interval_angle_error_deg
    )
    # Feedback answers "sound but unstable?"; a plan that one interval alone cannot reproduce
    # does not obey the dynamics, and correcting it would only make another motion.
    if verdict != "realisable" and consistent:
        tracking = track(sol, sch, th)
        reasons.append(tracking.summary())
    dev_max = {c: _finite_max(np.abs(dev[:, k])) for k, c in enumerate(coords)}
    with np.errstate(all="ignore"):
        rms = {c: float(np.sqrt(np.mean(dev[:, k] ** 2))) for k, c in enumerate(coords)}
    # The unpowered flight is the lamp's lower bound of the power objective; for other models
    # "unpowered" is not a meaningful reference (a fixed base hangs still).
    ref = unpowered_reference(sol.problem, th) if reference and cs.kind == "thesis" else None
    if ref is not None:
        reasons.append(ref["summary"])
    return Validation(
        verdict=verdict,
        reasons=tuple(reasons),
        thresholds=th,
        replay=rep,
        intervals=loc,
        invariants=inv,
        replay_invariants=rinv,
        resolution=res,
        max_base_deviation_m=g_base,
        max_angle_deviation_deg=g_angle,
        max_abs_deviation=dev_max,
        rms_deviation=rms,
        final_pose_error={c: float(final_err[k]) for k, c in enumerate(coords)},
        max_interval_error=local,
        amplification=float(amplification),
        reference=ref,
        coordinates=cs,
        stiffness_controls=controls_are_stiffness(m),
        feedback=tracking,
    )


def unpowered_problem(problem: Problem) -> Problem:
    """The same poses and mesh with every spring held at ~0 (1e-9 N.m/rad): free flight.

    Solved with Hermite-Simpson and exact derivatives (symbolic backend); MuJoCo judges it.
    """
    nu = len(problem.ctrl_lower)
    return dataclasses.replace(
        problem,
        name=f"{problem.name} (unpowered)",
        ctrl_lower=(0.0,) * nu,
        ctrl_upper=(1e-9,) * nu,
        ctrl_guess=(0.0,) * nu,
        transcription="hermite_simpson",
        backend="symbolic",
        max_stiffness_omega_h=None,
        max_angle_step=None,
        ipopt_options={},
    )


def unpowered_reference(problem: Problem, thresholds: Thresholds) -> dict:
    """Does an unpowered flight between the same poses exist, and does MuJoCo reproduce it?"""
    from ..nlp.solve import solve

    sol = solve(unpowered_problem(problem))
    out = {
        "status": sol.status,
        "iterations": sol.iterations,
        "objective": sol.objective,
        "solve_seconds": sol.solve_seconds,
    }
    if sol.status != "converged":
        out["summary"] = (
            f"no unpowered flight found between these poses ({sol.status}): the "
            "power objective's lower bound 0 may not be reachable"
        )
        return out
    v = validate(sol, thresholds=thresholds)
    out.update(
        verdict=v.verdict,
        max_base_deviation_m=v.max_base_deviation_m,
        max_angle_deviation_deg=v.max_angle_deviation_deg,
        takeoff_qvel=[float(x) for x in sol.trajectory.qvel[0]],
    )
    out["summary"] = (
        f"an unpowered flight (power 0, the objective's lower bound) exists between these poses; "
        f"MuJoCo replays it to {v.max_base_deviation_m:.2g} m / "
        f"{v.max_angle_deviation_deg:.2g} deg ({v.verdict})"
    )
    return out
