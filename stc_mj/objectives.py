"""Objectives: integrals over the motion, approximated with the transcription's quadrature.

power (the thesis's MPA): J = integral of P(t)^2 dt, in W^2.s, where P = sum_j F_j w_j is the
  total mechanical power of the actuators (spring torque F_j = k_j (r_j - theta_j) in N.m times
  the joint's angular velocity w_j in rad/s).
base_path (MTB): J = integral of |b(t) - c(t)|^2 dt, in m^2.s: b the base point (x0, y0), c(t) a
  cubic Bezier curve timed uniformly in arc length (or in its parameter).
com_path (MTC): the same with the whole figure's centre of mass instead of the base point.
  base_path and com_path belong to planar chains (the lamp, a [figure]): x-z plane.
effort: J = integral of sum_j ctrl_j^2 dt, in the controls' units squared times s.
force: J = integral of sum_j F_j^2 dt (actuator forces, N^2.s or (N.m)^2.s).
site_path: J = integral of |p(t) - c(t)|^2 dt, m^2.s, for a named site (or a body's centre of
  mass) p and a curve c given by samples (t, x, y, z) joined linearly in time, or by a 3-D
  Bezier curve from the point's position in the initial pose to that in the final pose.
The thesis reports its values without saying how it weights the points (its path values grow in
proportion to the partition count, like a plain sum over nodes); ours are time integrals, so
compare motions, not these numbers.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, cast

import casadi as ca
import numpy as np

from .dynamics.kinematics import Kinematics
from .transcription import Layout, Points

if TYPE_CHECKING:
    from .problem import Problem


def bezier(control: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Points (len(u), d) of the cubic Bezier curve with control points (4, d) at parameters u."""
    u = np.asarray(u, float)[:, None]
    b = [(1 - u) ** 3, 3 * u * (1 - u) ** 2, 3 * u**2 * (1 - u), u**3]
    return cast(np.ndarray, sum(bi * ci for bi, ci in zip(b, control, strict=True)))


def bezier_targets(control: np.ndarray, s: np.ndarray, timing: str) -> np.ndarray:
    """Points (len(s), d) of the Bezier curve at fractions s of the motion, timed uniformly in
    its parameter ("parameter") or in its arc length ("arc_length")."""
    if timing == "parameter":
        return bezier(control, s)
    u = np.linspace(0.0, 1.0, 4001)
    pts = bezier(control, u)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    return bezier(control, np.interp(s * arc[-1], arc, u))


def path_targets(problem: Problem, t: np.ndarray) -> np.ndarray:
    """The planar curve's point c(t) (len(t), 2) of base_path / com_path, metres (x, z)."""
    p0, p3 = problem.initial_qpos[:2], problem.final_qpos[:2]
    control = np.array([p0, *problem.bezier, p3], float)
    return bezier_targets(control, np.asarray(t, float) / problem.duration, problem.path_timing)


def site_path_targets(problem: Problem, kin: Kinematics, t: np.ndarray) -> np.ndarray:
    """site_path's curve c(t) (len(t), 3), metres (world x, y, z)."""
    t = np.asarray(t, float)
    if problem.path_samples:
        rows = np.array(problem.path_samples, float)
        return np.column_stack([np.interp(t, rows[:, 0], rows[:, k]) for k in (1, 2, 3)])
    assert problem.path_point is not None  # Problem requires it for site_path
    point = kin.point(problem.path_point)[0]
    p0 = np.array(point(problem.initial_qpos)).ravel()
    p3 = np.array(point(problem.final_qpos)).ravel()
    control = np.array([p0, *problem.bezier, p3], float)
    return bezier_targets(control, t / problem.duration, problem.path_timing)


def _planar(problem: Problem, kin: Kinematics, name: str) -> None:
    if not kin.planar:
        raise ValueError(
            f"objective {name} needs a planar chain (base slides x, z and a hinge); for "
            "another model use site_path with path_point = a site or body name"
        )


def _forces(kin: Kinematics, name: str) -> None:
    if kin.actuator_force is None:
        raise ValueError(
            f"objective {name} needs modelled actuator forces: {kin.unmodelled_actuators}"
        )


def power_integrand(problem, kin: Kinematics, lay: Layout, p: Points) -> ca.MX:
    """P(t)^2 at every point, (1, npts), W^2."""
    _forces(kin, "power")
    assert kin.power is not None  # modelled together with actuator_force
    return kin.power.map(lay.npts)(p.q, p.v, p.ctrl) ** 2


def effort_integrand(problem, kin: Kinematics, lay: Layout, p: Points) -> ca.MX:
    """sum_j ctrl_j^2 at every point, (1, npts)."""
    return ca.sum1(p.ctrl**2)


def force_integrand(problem, kin: Kinematics, lay: Layout, p: Points) -> ca.MX:
    """sum_j F_j^2 at every point, (1, npts), N^2 or (N.m)^2."""
    _forces(kin, "force")
    assert kin.actuator_force is not None  # _forces raised otherwise
    return ca.sum1(kin.actuator_force.map(lay.npts)(p.q, p.v, p.ctrl) ** 2)


def base_path_integrand(problem, kin: Kinematics, lay: Layout, p: Points) -> ca.MX:
    """|base - c(t)|^2 at every point, m^2."""
    _planar(problem, kin, "base_path")
    c = ca.DM(path_targets(problem, lay.t).T)
    return ca.sum1((p.q[0:2, :] - c) ** 2)


def com_path_integrand(problem, kin: Kinematics, lay: Layout, p: Points) -> ca.MX:
    """|centre of mass - c(t)|^2 in the x-z plane at every point, m^2."""
    _planar(problem, kin, "com_path")
    c = ca.DM(path_targets(problem, lay.t).T)
    com = kin.centre_of_mass.map(lay.npts)(p.q)
    return ca.sum1((com[[0, 2], :] - c) ** 2)


def site_path_integrand(problem, kin: Kinematics, lay: Layout, p: Points) -> ca.MX:
    """|p(t) - c(t)|^2 at every point, m^2."""
    assert problem.path_point is not None  # Problem requires it for site_path
    point = kin.point(problem.path_point)[0]
    c = ca.DM(site_path_targets(problem, kin, lay.t).T)
    return ca.sum1((point.map(lay.npts)(p.q) - c) ** 2)


INTEGRANDS = {
    "power": power_integrand,
    "base_path": base_path_integrand,
    "com_path": com_path_integrand,
    "effort": effort_integrand,
    "force": force_integrand,
    "site_path": site_path_integrand,
}
OBJECTIVES = tuple(INTEGRANDS)  # the objectives' one registry: name -> integrand


def objective_terms(text: str) -> tuple[tuple[float, str], ...]:
    """'power' or a weighted sum like 'com_path + 0.1*power' -> ((weight, name), ...)."""
    terms = []
    for part in str(text).split("+"):
        weight, _, name = part.strip().rpartition("*")
        name = name.strip()
        if name not in OBJECTIVES:
            raise ValueError(
                f"unknown objective '{name}' in '{text}'; accepted: "
                f"{', '.join(OBJECTIVES)}, or a sum like 'com_path + 0.1*power'"
            )
        try:
            w = float(weight) if weight.strip() else 1.0
        except ValueError:
            raise ValueError(
                f"objective weight '{weight.strip()}' in '{text}' is not a number"
            ) from None
        if not math.isfinite(w) or w <= 0:
            raise ValueError(f"objective weight {w} in '{text}' must be > 0 and finite")
        terms.append((w, name))
    return tuple(terms)


def objective_expression(
    problem: Problem, kin: Kinematics, lay: Layout, p: Points, weights: ca.MX | None = None
) -> ca.MX:
    """Sum over the problem's terms of weight * (quadrature of the term's integrand).

    weights: the quadrature weights as expressions (free phase durations), else the layout's."""
    total = 0
    q_w = ca.DM(lay.weights) if weights is None else weights
    for w, name in objective_terms(problem.objective):
        total += w * ca.dot(q_w, ca.vec(INTEGRANDS[name](problem, kin, lay, p)))
    return cast(ca.MX, total)  # objective_terms gives at least one term


def node_sum_expression(problem: Problem, kin: Kinematics, lay: Layout, p: Points) -> ca.MX:
    """The thesis-comparable value: the integrands summed over the nodes without time weights
    (the thesis's path values grow in proportion to the partition count, as this does)."""
    total = 0
    nodes = ca.DM(lay.is_node.astype(float))
    for w, name in objective_terms(problem.objective):
        total += w * ca.dot(nodes, ca.vec(INTEGRANDS[name](problem, kin, lay, p)))
    return cast(ca.MX, total)  # objective_terms gives at least one term
