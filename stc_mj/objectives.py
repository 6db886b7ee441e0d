"""Objectives: integrals over the motion, approximated with the transcription's quadrature.

power (the thesis's MPA): J = integral of P(t)^2 dt, in W^2.s, where P = sum_j F_j w_j is the
  total mechanical power of the actuators (spring torque F_j = k_j (r_j - theta_j) in N.m times
  the joint's angular velocity w_j in rad/s).
base_path (MTB): J = integral of |b(t) - c(t)|^2 dt, in m^2.s: b the base point (x0, y0), c(t) a
  cubic Bezier curve timed uniformly in arc length (or in its parameter).
com_path (MTC): the same with the whole figure's centre of mass instead of the base point.
The thesis reports its values without saying how it weights the points (its path values grow in
proportion to the partition count, like a plain sum over nodes); ours are time integrals, so
compare motions, not these numbers.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .problem import Problem, objective_terms
from .symbolic import SymbolicModel
from .transcription import Layout, Points


def bezier(control: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Points (len(u), 2) of the cubic Bezier curve with control points (4, 2) at parameters u."""
    u = np.asarray(u, float)[:, None]
    b = [(1 - u) ** 3, 3 * u * (1 - u) ** 2, 3 * u**2 * (1 - u), u**3]
    return sum(bi * ci for bi, ci in zip(b, control, strict=True))


def path_targets(problem: Problem, t: np.ndarray) -> np.ndarray:
    """The curve's point c(t) (len(t), 2) for the problem's path and timing, metres."""
    p0, p3 = problem.initial_qpos[:2], problem.final_qpos[:2]
    control = np.array([p0, *problem.bezier, p3], float)
    s = np.asarray(t, float) / problem.duration
    if problem.path_timing == "parameter":
        return bezier(control, s)
    u = np.linspace(0.0, 1.0, 4001)
    pts = bezier(control, u)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    return bezier(control, np.interp(s * arc[-1], arc, u))


def power_integrand(problem, sym: SymbolicModel, lay: Layout, p: Points) -> ca.MX:
    """P(t)^2 at every point, (1, npts), W^2."""
    return sym.power.map(lay.npts)(p.q, p.v, p.ctrl) ** 2


def base_path_integrand(problem, sym: SymbolicModel, lay: Layout, p: Points) -> ca.MX:
    """|base - c(t)|^2 at every point, m^2."""
    c = ca.DM(path_targets(problem, lay.t).T)
    return ca.sum1((p.q[0:2, :] - c) ** 2)


def com_path_integrand(problem, sym: SymbolicModel, lay: Layout, p: Points) -> ca.MX:
    """|centre of mass - c(t)|^2 at every point, m^2."""
    c = ca.DM(path_targets(problem, lay.t).T)
    return ca.sum1((sym.centre_of_mass.map(lay.npts)(p.q) - c) ** 2)


INTEGRANDS = {
    "power": power_integrand,
    "base_path": base_path_integrand,
    "com_path": com_path_integrand,
}


def objective_expression(problem: Problem, sym: SymbolicModel, lay: Layout, p: Points) -> ca.MX:
    """Sum over the problem's terms of weight * (quadrature of the term's integrand)."""
    total = 0
    for w, name in objective_terms(problem.objective):
        total += w * ca.dot(ca.DM(lay.weights), ca.vec(INTEGRANDS[name](problem, sym, lay, p)))
    return total


def node_sum_expression(problem: Problem, sym: SymbolicModel, lay: Layout, p: Points) -> ca.MX:
    """The thesis-comparable value: the integrands summed over the nodes without time weights
    (the thesis's path values grow in proportion to the partition count, as this does)."""
    total = 0
    nodes = ca.DM(lay.is_node.astype(float))
    for w, name in objective_terms(problem.objective):
        total += w * ca.dot(nodes, ca.vec(INTEGRANDS[name](problem, sym, lay, p)))
    return total
