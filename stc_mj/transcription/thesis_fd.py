"""The thesis's scheme: positions and controls at the N + 1 nodes, central finite differences.

v_i = (q_{i+1} - q_{i-1}) / 2h and a_i = (q_{i+1} - 2 q_i + q_{i-1}) / h^2 at the interior nodes,
where the dynamics are enforced; at the two end nodes v and a come from second-order one-sided
differences and the dynamics are not enforced (as in the thesis, whose Newtonian constraints hold
at interior points). No defects: the differences are the scheme. Between nodes q and ctrl are
linear. Integrals by the trapezoid rule. Known weakness: odd and even nodes decouple, so a zig-zag
motion can look like zero velocity at every node.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .base import Decision, Layout, Points, Transcription, uniform_nodes


def _differences(q, h: float):
    """v and a at every node from q (n, N + 1); works on numpy and CasADi."""
    symbolic = isinstance(q, (ca.MX, ca.SX, ca.DM))
    vi = (q[:, 2:] - q[:, :-2]) / (2 * h)
    ai = (q[:, 2:] - 2 * q[:, 1:-1] + q[:, :-2]) / h**2
    v0 = (-3 * q[:, 0] + 4 * q[:, 1] - q[:, 2]) / (2 * h)
    vn = (3 * q[:, -1] - 4 * q[:, -2] + q[:, -3]) / (2 * h)
    a0 = (2 * q[:, 0] - 5 * q[:, 1] + 4 * q[:, 2] - q[:, 3]) / h**2
    an = (2 * q[:, -1] - 5 * q[:, -2] + 4 * q[:, -3] - q[:, -4]) / h**2
    if symbolic:
        return ca.horzcat(v0, vi, vn), ca.horzcat(a0, ai, an)
    col = lambda x: np.asarray(x).reshape(-1, 1)  # noqa: E731
    return np.hstack([col(v0), vi, col(vn)]), np.hstack([col(a0), ai, col(an)])


class ThesisFD(Transcription):
    """The thesis's central finite differences (see the module docstring): N + 1 nodes."""

    name = "thesis_fd"
    order = 2
    description = "the thesis's central finite differences of node positions"

    def layout(self, duration: float, partitions: int, steps=None) -> Layout:
        """The nodes, dynamics at the interior ones, trapezoid weights; partitions >= 3; a
        uniform mesh only (the central differences assume one step)."""
        if steps is not None and np.ptp(np.asarray(steps, float)) > 1e-12 * max(duration, 1.0):
            raise ValueError("thesis_fd needs a uniform mesh (no free phase durations)")
        if partitions < 3:
            raise ValueError(f"thesis_fd needs partitions >= 3 (got {partitions})")
        t = uniform_nodes(duration, partitions)
        h = duration / partitions
        w = np.full(t.size, h)
        w[[0, -1]] = h / 2
        dyn = np.ones(t.size, bool)
        dyn[[0, -1]] = False
        return Layout(t, np.ones(t.size, bool), dyn, w, duration, partitions)

    def decision(self, layout: Layout, nq: int, nu: int) -> Decision:
        """Decision variables q and ctrl only; v and a are their differences."""
        q = ca.MX.sym("q", nq, layout.npts)
        u = ca.MX.sym("ctrl", nu, layout.npts)
        v, a = _differences(q, layout.h)
        return Decision(
            w=ca.vertcat(ca.vec(q), ca.vec(u)), points=Points(q, v, a, u), blocks=("q", "ctrl")
        )

    def defects(self, layout: Layout, p: Points, steps=None) -> list:
        """None: the finite differences are the scheme."""
        return []

    def segment(self, layout: Layout, p: Points, i: int, tau) -> tuple:
        """(q, v, ctrl), each linear between nodes i and i + 1."""
        s = tau / layout.h

        def lin(x):
            return x[:, i : i + 1] + (x[:, i + 1 : i + 2] - x[:, i : i + 1]) * s

        return lin(p.q), lin(p.v), lin(p.ctrl)


def points_from_positions(layout: Layout, q: np.ndarray, ctrl: np.ndarray) -> Points:
    """Point values of the scheme given node positions (nq, N + 1) and controls (nu, N + 1)."""
    v, a = _differences(np.asarray(q, float), layout.h)
    return Points(np.asarray(q, float), v, a, np.asarray(ctrl, float))
