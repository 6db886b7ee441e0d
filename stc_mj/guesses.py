"""Initial guesses for the solver: the thesis's, a ballistic one, and warm starts.

All return Points at the given times (MuJoCo units): q, v, a consistent with each other by
finite differences of the guessed q (except the thesis's linear guess, which has v constant and
a = 0 as the thesis had it), ctrl constant at the problem's ctrl_guess.

  linear      angles and base interpolated linearly between the poses (thesis, power)
  base_path   base point on the Bezier curve, angles linear (thesis, base_path)
  com_path    centre of mass on the curve, angles linear (thesis, com_path)
  ballistic   centre of mass on the free-flight parabola between the poses' centres of mass,
              angles linear: the motion every unpowered flight follows
  rollout     MuJoCo's simulation of a given control schedule (rollout.py)
  auto        the thesis's choice for the objective (linear, base_path or com_path); linear
              for every other objective and for models that are not planar chains
base_path, com_path and ballistic move a planar chain's base (the lamp, a [figure]).
"""

from __future__ import annotations

import numpy as np

from .contacts import vertical_base_dof
from .dynamics.kinematics import Kinematics
from .objectives import path_targets
from .options import GUESSES, SolveOptions
from .phases import boundaries
from .problem import OBJECTIVES, Problem, objective_terms
from .rollout import rollout_guess
from .solution import Solution
from .transcription import Points, get_transcription

THESIS_GUESS = {"power": "linear", "base_path": "base_path", "com_path": "com_path"}


def auto_guess(problem: Problem) -> str:
    """The thesis's guess for the objective: of a weighted sum, the term with the largest weight
    decides (ties: the first in OBJECTIVES), whatever the order the terms are written in;
    linear for every other objective and for models that are not planar chains."""
    if not problem.model.is_planar_chain:
        return "linear"
    w, name = max(objective_terms(problem.objective), key=lambda t: (t[0], -OBJECTIVES.index(t[1])))
    return THESIS_GUESS.get(name, "linear")


def ctrl_start(problem: Problem, options: SolveOptions) -> np.ndarray:
    """(nu,) the controls' starting value: options.ctrl_guess, else 0 clipped into the bounds."""
    if options.ctrl_guess is not None:
        return np.array(options.ctrl_guess, float)
    return np.clip(0.0, np.array(problem.ctrl_lower), np.array(problem.ctrl_upper))


def _linear_q(problem: Problem, t: np.ndarray) -> np.ndarray:
    q0, q1 = np.array(problem.initial_qpos), np.array(problem.final_qpos)
    return q0[:, None] + (q1 - q0)[:, None] * (t / problem.duration)[None, :]


def _phased_q(problem: Problem, t: np.ndarray) -> np.ndarray:
    """With contact phases: the initial pose held through a first stance and the final pose
    through a last one (the feet stay where they are), linear in between."""
    b = boundaries(problem.phases)
    kinds = [ph.kind for ph in problem.phases]
    t0 = b[1] if kinds[0] == "stance" and len(kinds) > 1 else 0.0
    t1 = b[-2] if kinds[-1] == "stance" and len(kinds) > 1 else problem.duration
    s = np.clip((t - t0) / max(t1 - t0, 1e-12), 0.0, 1.0)
    q0, q1 = np.array(problem.initial_qpos), np.array(problem.final_qpos)
    q = q0[:, None] + (q1 - q0)[:, None] * s[None, :]
    try:
        z = vertical_base_dof(problem.model.mj)[0]
    except ValueError:  # no floating base: nothing to lift
        return q
    g = float(-problem.model.mj.opt.gravity[2])
    for i, ph in enumerate(problem.phases):  # flights follow the free-fall parabola
        if ph.kind == "flight":
            a, e = b[i], b[i + 1]
            inside = (t > a) & (t < e)
            q[z, inside] += 0.5 * g * (t[inside] - a) * (e - t[inside])
    return q


def _with_derivatives(q: np.ndarray, t: np.ndarray, ctrl: np.ndarray) -> Points:
    v = np.gradient(q, t, axis=1, edge_order=2)
    a = np.gradient(v, t, axis=1, edge_order=2)
    return Points(q, v, a, ctrl)


def _com_xz(kin: Kinematics, q: np.ndarray) -> np.ndarray:
    """Centre of mass (x, z) (2, n) for each column of q."""
    return np.array(kin.centre_of_mass.map(q.shape[1])(q))[[0, 2], :]


def _com_offset(kin: Kinematics, q: np.ndarray) -> np.ndarray:
    """Centre of mass minus base point (2, n) for each column of q."""
    return _com_xz(kin, q) - q[0:2, :]


def initial_guess(problem: Problem, options: SolveOptions, t: np.ndarray) -> Points:
    """Guess of kind options.guess at times t (npts,) (see module docstring)."""
    kind, kin = options.guess, problem.model.kinematics
    if kind not in GUESSES:
        raise ValueError(f"unknown guess '{kind}'; accepted: {', '.join(GUESSES)}")
    if kind == "auto":
        kind = auto_guess(problem)
    if kind == "rollout":  # MuJoCo's simulation of a control schedule (rollout.py)
        return rollout_guess(
            problem, options.rollout_ctrl, t, problem.duration / options.partitions
        )
    if kind != "linear" and not problem.model.is_planar_chain:
        raise ValueError(
            f"guess '{kind}' moves a planar chain's base; this model is not one: use linear"
        )
    c0 = ctrl_start(problem, options)
    nu = c0.size
    ctrl = np.repeat(c0[:, None], t.size, axis=1)
    q = _linear_q(problem, t)
    if problem.phases and kind == "linear":
        return _with_derivatives(_phased_q(problem, t), t, ctrl)
    if kind == "linear":
        q0, q1 = np.array(problem.initial_qpos), np.array(problem.final_qpos)
        v = np.repeat(((q1 - q0) / problem.duration)[:, None], t.size, axis=1)
        return Points(q, v, np.zeros_like(v), ctrl.reshape(nu, t.size))
    if kind == "base_path":
        q[0:2, :] = path_targets(problem, t).T
    elif kind == "com_path":
        q[0:2, :] = path_targets(problem, t).T - _com_offset(kin, q)
    else:  # ballistic
        ends = np.array([problem.initial_qpos, problem.final_qpos]).T
        c0, c1 = _com_xz(kin, ends).T
        s = t / problem.duration
        com = c0[:, None] + (c1 - c0)[:, None] * s[None, :]
        com[1] += 0.5 * -kin.gravity[2] * t * (problem.duration - t)
        q[0:2, :] = com - _com_offset(kin, q)
    return _with_derivatives(q, t, ctrl)


def warm_start(previous: Solution, t: np.ndarray) -> Points:
    """An earlier solution resampled at times t with its own transcription's interpolant (any
    mesh: coarse-to-fine included); accelerations linear between its points."""
    p, o = previous.problem, previous.options
    tr = get_transcription(o.transcription)
    lay = previous.layout
    if abs(t[-1] - p.duration) > 1e-9:
        raise ValueError(f"warm start: the earlier run lasts {p.duration} s, this one {t[-1]} s")
    q, v, ctrl = tr.sample(lay, previous.trajectory.points(), t)
    traj = previous.trajectory
    a = np.array([np.interp(t, traj.t, traj.qacc[:, j]) for j in range(traj.qacc.shape[1])])
    return Points(q.T, v.T, a, ctrl.T)
