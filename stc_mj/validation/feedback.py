"""Replay with feedback: can the plan be followed when small errors are corrected?

The open-loop replay answers "does the schedule alone reproduce the motion". A motion through an
unstable pose (an upright pendulum, a chaotic double pendulum) never does: errors of 1e-7 grow
without bound, whatever the mesh. Such a plan is still physically sound if modest corrections
keep the simulation on it. This module checks exactly that, with a time-varying LQR tracker:

1. MuJoCo's own linearisation of one physics step, x+ = A_k x + B_k u (`mjd_transitionFD`,
   centred differences), at the plan's state and control at every physics step of the replay
   schedule, at the replay's step (mjd_transitionFD refuses RK4: an RK4 model is linearised
   with Euler, which only shapes the gains; the closed loop runs the model's own integrator);
2. the Riccati recursion backwards from the end for gains K_k, with weights set from the
   verdict's thresholds: a position error of max_base_deviation_m (slides) or
   max_angle_deviation_deg (hinges) costs as much as a correction of 10% of the control's span;
3. the closed-loop simulation u_k = u_plan,k - K_k (x_k - x_plan,k), clipped to the controls'
   bounds (MuJoCo would clamp to ctrlrange anyway), from the plan's first state.

Reported: the deviations of the tracked simulation, the largest correction as a fraction of
each control's span, and the fraction of steps where the correction hit a bound (saturated:
the plan leaves no authority to correct). State x = (qpos tangent, qvel) as MuJoCo orders it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from ..dynamics.inverse import derivative_model
from ..solution import Solution
from ..transcription import get_transcription
from .replay import Schedule, collected_warnings, position_angle, replay_model

CORRECTION_SHARE = 0.1  # a threshold-sized error is worth a correction of 10% of the span
FD_EPS = 1e-6


@dataclass(frozen=True, eq=False)
class Tracking:
    """The feedback replay's outcome; deviations in the model's coordinates (m, deg)."""

    max_position_m: float
    max_angle_deg: float
    max_correction: tuple[float, ...]  # per actuator, fraction of its span
    saturated_fraction: float  # steps where some clipped correction met a bound
    tracked: bool  # within the verdict's deviation thresholds
    deviation: np.ndarray  # (nstep + 1, nq)
    ctrl: np.ndarray  # (nstep, nu) as applied

    def to_dict(self) -> dict:
        """JSON-ready deviations (m, deg), corrections (fraction of span) and the outcome."""
        return {
            "max_position_deviation_m": self.max_position_m,
            "max_angle_deviation_deg": self.max_angle_deg,
            "max_correction_of_span": list(self.max_correction),
            "saturated_fraction": self.saturated_fraction,
            "tracked": self.tracked,
        }

    def summary(self) -> str:
        """One sentence: how closely the feedback replay follows the plan, and at what cost."""
        worst = max(self.max_correction, default=0.0)
        text = (
            f"with time-varying LQR feedback the replay follows the plan to "
            f"{self.max_position_m:.3g} m / {self.max_angle_deg:.3g} deg, correcting by up to "
            f"{100 * worst:.3g}% of the control range"
        )
        if self.saturated_fraction > 0:
            text += f" (at a bound on {100 * self.saturated_fraction:.2g}% of the steps)"
        if self.tracked:
            return text + ": realisable with feedback"
        return text + ": not even with feedback"


def _spans(sol: Solution, u_plan: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lower, upper, span) of each control: its bounds, or the plan's own range if unbounded."""
    lo = np.array(sol.problem.ctrl_lower, float)
    hi = np.array(sol.problem.ctrl_upper, float)
    own = np.ptp(u_plan, axis=0) if len(u_plan) else np.zeros(lo.size)
    span = np.where(np.isfinite(hi - lo), hi - lo, np.maximum(own, 1.0))
    return lo, hi, span


def _weights(coords, thresholds, h: float) -> np.ndarray:
    """Diagonal state weights: 1 / tolerance^2 for positions; velocities at tolerance / h."""
    tol = np.where(
        coords.is_angle, math.radians(thresholds.max_angle_deviation_deg),
        thresholds.max_base_deviation_m,
    )  # fmt: skip
    return np.concatenate([1 / tol**2, (h / tol) ** 2])


def track(sol: Solution, sch: Schedule, thresholds) -> Tracking:
    """The feedback replay (see module docstring) on the schedule of the open-loop replay."""
    m = replay_model(sol, sch)
    d = mujoco.MjData(m)
    lin = derivative_model(m)  # Euler for RK4 models; the same step
    d_lin = mujoco.MjData(lin)
    nq, nv, nu = m.nq, m.nv, m.nu
    tr = get_transcription(sol.options.transcription)
    lay = sol.layout
    q_plan, v_plan, _ = tr.sample(lay, sol.trajectory.points(), sch.t)
    u_plan = sch.ctrl
    nstep = len(u_plan)
    coords = sol.model.coordinates
    lo, hi, span = _spans(sol, u_plan)

    a_mats = np.zeros((nstep, 2 * nv, 2 * nv))
    b_mats = np.zeros((nstep, 2 * nv, nu))
    dt = sch.dt  # each mesh interval's own physics step (replay.schedule)
    with collected_warnings():  # MuJoCo's warnings must not go to MUJOCO_LOG.TXT
        for k in range(nstep):
            lin.opt.timestep = dt[k]
            d_lin.qpos[:], d_lin.qvel[:], d_lin.ctrl[:] = q_plan[k], v_plan[k], u_plan[k]
            mujoco.mjd_transitionFD(lin, d_lin, FD_EPS, True, a_mats[k], b_mats[k], None, None)

    q_w = np.diag(_weights(coords, thresholds, sol.h))
    r_w = np.diag(1.0 / (CORRECTION_SHARE * span) ** 2)
    gains = np.zeros((nstep, nu, 2 * nv))
    pmat = q_w.copy()
    for k in range(nstep - 1, -1, -1):
        a, b = a_mats[k], b_mats[k]
        bp = b.T @ pmat
        gains[k] = np.linalg.solve(r_w + bp @ b, bp @ a)
        pmat = q_w + a.T @ pmat @ (a - b @ gains[k])
        pmat = 0.5 * (pmat + pmat.T)

    d.qpos[:], d.qvel[:] = q_plan[0], v_plan[0]
    d.time = 0.0
    qpos = np.full((nstep + 1, nq), np.nan)
    qpos[0] = d.qpos
    applied = np.array(u_plan, float, copy=True)
    saturated = 0
    err = np.empty(2 * nv)
    with np.errstate(all="ignore"), collected_warnings():
        for k in range(nstep):
            mujoco.mj_differentiatePos(m, err[:nv], 1.0, q_plan[k], d.qpos)
            err[nv:] = d.qvel - v_plan[k]
            u = u_plan[k] - gains[k] @ err
            if not (np.all(np.isfinite(u)) and np.all(np.isfinite(d.qacc))):
                break  # diverged: the rest stays NaN and the deviation infinite
            clipped = np.clip(u, lo, hi)
            saturated += bool(np.any(np.abs(clipped - u) > 1e-12))
            d.ctrl[:] = clipped
            applied[k] = clipped
            m.opt.timestep = dt[k]
            mujoco.mj_step(m, d)
            qpos[k + 1] = d.qpos
    dev = coords.from_qpos(qpos) - coords.from_qpos(q_plan)
    base, angle = position_angle(coords, dev)
    finite = np.isfinite(dev).all()
    g_base = float(base.max()) if finite else math.inf
    g_angle = float(angle.max()) if finite else math.inf
    correction = np.abs(applied - u_plan).max(axis=0) / span if nstep else np.zeros(nu)
    return Tracking(
        max_position_m=g_base,
        max_angle_deg=g_angle,
        max_correction=tuple(float(c) for c in correction),
        saturated_fraction=saturated / max(nstep, 1),
        tracked=bool(
            finite
            and g_base <= thresholds.max_base_deviation_m
            and g_angle <= thresholds.max_angle_deviation_deg
        ),
        deviation=dev,
        ctrl=applied,
    )
