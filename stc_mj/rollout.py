"""A starting motion from MuJoCo's forward simulation of a control schedule (guess "rollout").

Where the default guesses hold the poses and lift a base on a parabola, a motion with contact
phases can need a start that already moves like the real thing: a spring-driven push-off and
flight cannot be found from a lamp that floats up with frozen joints (the springs-only Luxo
hop: infeasible in 727 iterations from the default guess, converged in 39 from a rollout). The
schedule is data, rows (t, u_1 .. u_nu): each control held from its row's time (s) until the
next row. MuJoCo simulates it from the initial pose at rest on the model the plan will be
judged on: with contact phases the judge's contact model for the mesh step
(validation/contact_model.py: the floor's contact resolved at h / 5, so the feet neither sink
nor bounce as MuJoCo's default solref lets them), else the contact-free model the plan is
solved on. The simulation gives
every point's q and v, its acceleration the mean over the points' spacing around the point (an
impact in the simulation is then a finite acceleration), and the schedule's controls clipped
into the problem's bounds.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from .problem import Problem
from .transcription import Points


def check_schedule(rows, nu: int | None = None) -> tuple[tuple[float, ...], ...]:
    """The schedule as tuples of floats; ValueError naming the row when it is not rows of
    (t, u_1 .. u_nu) with t starting at 0 and increasing (nu None: not checked yet)."""
    out = tuple(tuple(float(x) for x in row) for row in rows)
    if not out:
        raise ValueError("rollout_ctrl: give at least one row (t, one control per actuator)")
    width = len(out[0])
    for i, row in enumerate(out):
        if len(row) != width or width < 2:
            raise ValueError(
                f"rollout_ctrl row {i + 1} has {len(row)} numbers; every row needs the same "
                f"number: t (s), then one control per actuator"
            )
        if not all(math.isfinite(x) for x in row):
            raise ValueError(f"rollout_ctrl row {i + 1} holds a number that is not finite: {row}")
        if i and row[0] <= out[i - 1][0]:
            raise ValueError(
                f"rollout_ctrl row {i + 1}: t = {row[0]:g} s must be after the row before "
                f"({out[i - 1][0]:g} s)"
            )
    if out[0][0] != 0.0:
        raise ValueError(f"rollout_ctrl: the first row's t must be 0 s (got {out[0][0]:g})")
    if nu is not None and width != nu + 1:
        raise ValueError(
            f"rollout_ctrl rows have {width - 1} controls; the model has {nu} actuators"
        )
    return out


def schedule_at(rows: tuple[tuple[float, ...], ...], t: np.ndarray) -> np.ndarray:
    """(len(t), nu) the schedule's controls at times t (s): each row held until the next."""
    times = np.array([r[0] for r in rows])
    values = np.array([r[1:] for r in rows])
    return values[np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(rows) - 1)]


def rollout_guess(problem: Problem, rows, t: np.ndarray, h: float) -> Points:
    """The simulated motion at the points t (s), (n, len(t)) arrays (see module docstring);
    h: the mesh step (s), for the contact model.

    Raises:
        ValueError: a schedule that does not fit the model, or a simulation that diverges."""
    m = problem.model.mj
    if problem.contact is not None:
        from .validation.contact_model import contact_model  # the judge's: imported when used

        m, _ = contact_model(problem.model, h, problem.contact.sites, problem.contact.floor)
    schedule = check_schedule(rows, m.nu)
    d = mujoco.MjData(m)
    d.qpos[:] = problem.initial_qpos
    mujoco.mj_forward(m, d)
    nstep = math.ceil(problem.duration / m.opt.timestep) + 2
    ts, qs, vs = np.empty(nstep + 1), np.empty((nstep + 1, m.nq)), np.empty((nstep + 1, m.nv))
    ts[0], qs[0], vs[0] = d.time, d.qpos, d.qvel
    for k in range(nstep):
        d.ctrl[:] = schedule_at(schedule, np.array([d.time]))[0]
        mujoco.mj_step(m, d)
        ts[k + 1], qs[k + 1], vs[k + 1] = d.time, d.qpos, d.qvel
        if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            raise ValueError(
                f"rollout_ctrl: MuJoCo's simulation of the schedule diverged at t = {d.time:.4g} s"
            )
    q = np.array([np.interp(t, ts, qs[:, j]) for j in range(m.nq)])
    v = np.array([np.interp(t, ts, vs[:, j]) for j in range(m.nv)])
    half = 0.5 * problem.duration / max(t.size - 1, 1)
    lo, hi = np.clip(t - half, 0, None), t + half
    a = np.array([(np.interp(hi, ts, v_j) - np.interp(lo, ts, v_j)) / (hi - lo) for v_j in vs.T])
    ctrl = np.clip(schedule_at(schedule, t), problem.ctrl_lower, problem.ctrl_upper).T
    return Points(q, v, a, ctrl)
