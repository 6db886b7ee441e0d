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
from typing import Any

import numpy as np

from ..outcome import Verdict
from ..solution import Solution
from ..units import Coordinates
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

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            x = getattr(self, f.name)
            if not (isinstance(x, (int, float)) and math.isfinite(x) and x > 0):
                raise ValueError(f"threshold {f.name} must be a finite number > 0 (got {x!r})")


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
    feedback: Tracking | None = None  # the replay with LQR feedback (when not realisable)

    def __repr__(self) -> str:
        return (
            f"Validation({self.verdict.value}: replay {self.replay.integrator} dt "
            f"{self.replay.timestep:.3g} s, max position {self.max_base_deviation_m:.3g} m, max "
            f"angle {self.max_angle_deviation_deg:.3g} deg, amplification "
            f"{self.amplification:.3g}x; {len(self.reasons)} reason(s))"
        )

    def to_dict(self) -> dict:
        """JSON-ready; a non-finite number (a diverged replay) becomes None."""
        return _json_safe(
            {
                "verdict": self.verdict.value,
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
            }
        )


def _json_safe(x: Any) -> Any:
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
    integrator: str = "rk4",
) -> Validation:
    """Judge a solution by replaying it in MuJoCo; solves nothing (see reference.py for the
    unpowered reference). timestep: the replay's physics step (s, must divide the mesh step;
    None: chosen, see replay.py); integrator: the replay's, "rk4" (default) or "model"."""
    th = thresholds or Thresholds()
    model = sol.model
    m = model.mj
    tr = sol.trajectory
    omega = spring_omega(m, tr.qpos, tr.ctrl)
    sch = schedule(sol, m, timestep, omega, integrator)
    rep = replay(sol, sch=sch)
    loc = interval_replay(sol, sch=sch)
    dev = rep.deviation
    cs = model.coordinates
    coords = cs.names
    base, angle = position_angle(cs, dev)
    g_base, g_angle = _finite_max(base), _finite_max(angle)
    final_err = cs.from_qpos(rep.simulated_qpos[-1]) - cs.from_qpos(
        np.array(sol.problem.final_qpos)
    )

    i_base = int(np.nanargmax(loc.base_m)) if np.isfinite(loc.base_m).any() else 0
    i_angle = int(np.nanargmax(loc.angle_deg)) if np.isfinite(loc.angle_deg).any() else 0
    l_base, l_angle = _finite_max(loc.base_m), _finite_max(loc.angle_deg)
    h = sol.h
    local = {
        "base_m": l_base,
        "base_interval": i_base,
        "base_t_s": i_base * h,
        "angle_deg": l_angle,
        "angle_interval": i_angle,
        "angle_t_s": i_angle * h,
    }

    res = resolution(omega, tr.t, sol.options.partitions, h, th.max_omega_h, model.actuator_names)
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
        verdict = Verdict.DIVERGED
        reasons.append(f"the replay diverged: {rep.divergence}")
    else:
        globally_ok = g_base <= th.max_base_deviation_m and g_angle <= th.max_angle_deviation_deg
        locally_ok = (
            l_base <= th.max_interval_base_error_m
            and l_angle <= th.max_interval_angle_error_deg
            and not loc.diverged
        )
        verdict = Verdict.REALISABLE if globally_ok and locally_ok else Verdict.NOT_REALISABLE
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
    spring = model.stiffness_per_ctrl > 0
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
    if verdict is not Verdict.REALISABLE and consistent:
        tracking = track(sol, sch, th)
        reasons.append(tracking.summary())
    dev_max = {c: _finite_max(np.abs(dev[:, k])) for k, c in enumerate(coords)}
    with np.errstate(all="ignore"):
        rms = {c: float(np.sqrt(np.mean(dev[:, k] ** 2))) for k, c in enumerate(coords)}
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
        coordinates=cs,
        stiffness_controls=model.controls_are_stiffness,
        feedback=tracking,
    )
