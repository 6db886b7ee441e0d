"""Landings with an impact: a site reaches the floor moving and the floor stops it at once.

With `Contact.landing = "impact"` every node where a site lands (phases.PointSchedule.impacts)
carries two states: the flight's end (q, v-, a-) and the stance's start (q, v+, a+), the node's
own v and a. Between them acts an impulse Lambda_c (N.s, world axes) at every site on the floor
there:

  M(q) (v+ - v-) = sum_c J_c(q)^T Lambda_c      impulse-momentum (N.s, N.m.s)
  J_c(q) v+ = 0                                 the sites stop (the stance pins, constraints.py)
  Lambda_z >= 0, |Lambda_t| <= mu Lambda_z      the floor pushes, within friction (bounds, rows)
  J_c,z(q) v- <= 0                              the landing sites approach the floor (m/s)
  qfrc_inverse(q, v-, a-) = qfrc_actuator(q, v-, u)   the flight's equations of motion there

The interval that ends at the node integrates (v-, a-) (its defects), the next one (v+, a+).
M(q) dv comes from the inverse dynamics itself: qfrc_inverse(q, 0, dv) - qfrc_inverse(q, 0, 0),
exact because the inverse dynamics is affine in the acceleration (the actuators' forces, the
same at both, cancel). The impulse is a decision variable scaled by the weight times one
second (of order 0.1 for a hop), like the forces (contact.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..problem import Problem
from ..transcription import Layout, Points
from .contact import ContactVariables

IMPULSE_UNIT_S = 1.0  # s: the impulse's variables are Lambda / (m g x 1 s)


@dataclass(frozen=True, eq=False)
class ImpactVariables:
    """The pre-impact states and impulses of one NLP, and the points they belong to."""

    nodes: tuple[int, ...]  # point index of every impact node
    sites: tuple[tuple[int, ...], ...]  # per impact: index (into contact.sites) of sites on floor
    landing: tuple[tuple[int, ...], ...]  # per impact: the sites among them that land there
    intervals: tuple[int, ...]  # per impact: the mesh interval that ends at its node
    v_pre: ca.MX  # (nv, nimpact) rad/s or m/s
    a_pre: ca.MX  # (nv, nimpact)
    impulse: ca.MX  # (3 nsite, nimpact) Lambda / (m g x 1 s), rows (x, y, z) per contact site
    weight: float  # N
    lbx: np.ndarray  # bounds of vertcat(vec(v_pre), vec(a_pre), vec(impulse))
    ubx: np.ndarray

    @property
    def w(self) -> ca.MX:
        """The variables in the order of lbx."""
        return ca.vertcat(ca.vec(self.v_pre), ca.vec(self.a_pre), ca.vec(self.impulse))

    @property
    def newton_seconds(self) -> ca.MX:
        """(3 nsite, nimpact) the impulses in N.s."""
        return self.weight * IMPULSE_UNIT_S * self.impulse


def impact_variables(
    problem: Problem, layout: Layout, cv: ContactVariables | None
) -> ImpactVariables | None:
    """The impacts' symbols and bounds on this mesh; None without landing "impact"."""
    if cv is None or not cv.schedule.impacts:
        return None
    nv, nsite = problem.model.mj.nv, len(cv.site_ids)
    impacts = cv.schedule.impacts
    n = len(impacts)
    node_of_point = np.cumsum(layout.is_node) - 1  # a node's index among the nodes
    nodes = tuple(k for k, _ in impacts)
    on_floor = tuple(tuple(s) for _, s in impacts)
    touchdown = cv.schedule.touchdown
    landing = tuple(
        tuple(j for j in s if k in touchdown[j]) for k, s in zip(nodes, on_floor, strict=True)
    )
    lo = np.zeros((n, nsite, 3))
    hi = np.zeros((n, nsite, 3))
    for i, s in enumerate(on_floor):
        for j in s:
            for a in cv.free_axes:
                lo[i, j, a] = 0.0 if a == 2 else -np.inf
                hi[i, j, a] = np.inf
    free = np.full(2 * nv * n, np.inf)
    return ImpactVariables(
        nodes=nodes,
        sites=on_floor,
        landing=landing,
        intervals=tuple(int(node_of_point[k]) - 1 for k in nodes),
        v_pre=ca.MX.sym("v_pre", nv, n),
        a_pre=ca.MX.sym("a_pre", nv, n),
        impulse=ca.MX.sym("impulse", 3 * nsite, n),
        weight=cv.weight,
        lbx=np.concatenate([-free, lo.reshape(n, 3 * nsite).ravel()]),
        ubx=np.concatenate([free, hi.reshape(n, 3 * nsite).ravel()]),
    )


def pre_impact_points(p: Points, iv: ImpactVariables) -> Points:
    """The points with (v-, a-) in place of (v+, a+) at every impact node: what the interval
    ending there integrates."""

    def swap(x: ca.MX, pre: ca.MX) -> ca.MX:
        cols = [x[:, k] for k in range(x.shape[1])]
        for i, k in enumerate(iv.nodes):
            cols[k] = pre[:, i]
        return ca.horzcat(*cols)

    return Points(p.q, swap(p.v, iv.v_pre), swap(p.a, iv.a_pre), p.ctrl)


def with_pre_impact_columns(expr: ca.MX, pre: ca.MX, iv: ImpactVariables) -> ca.MX:
    """expr (n, partitions) with the columns of the intervals ending at an impact taken from
    pre (the same expression on pre_impact_points)."""
    cols = [expr[:, i] for i in range(expr.shape[1])]
    for i in iv.intervals:
        cols[i] = pre[:, i]
    return ca.horzcat(*cols)


def impact_start(
    iv: ImpactVariables, layout: Layout, q: np.ndarray, v: np.ndarray, a: np.ndarray
) -> np.ndarray:
    """A starting point for the impact variables from the points' start (q, v, a: (n, npts)):
    the pre-impact velocity the positions' last difference before the node, its acceleration the
    node's, no impulse."""
    v_pre = np.stack([(q[:, k] - q[:, k - 1]) / (layout.t[k] - layout.t[k - 1]) for k in iv.nodes])
    v_pre = np.where(np.isfinite(v_pre), v_pre, v[:, list(iv.nodes)].T)
    a_pre = a[:, list(iv.nodes)].T
    return np.concatenate([v_pre.ravel(), a_pre.ravel(), np.zeros(iv.impulse.numel())])
