"""Hermite-Simpson collocation (separated form): values at nodes and interval midpoints.

With x = (q, v) and f = (v, a), on every interval with midpoint c:
    x_c = (x_i + x_{i+1}) / 2 + h/8 (f_i - f_{i+1})          (Hermite interpolation)
    x_{i+1} - x_i = h/6 (f_i + 4 f_c + f_{i+1})               (Simpson quadrature)
The dynamics hold at nodes and midpoints. Between points ctrl is the quadratic through its three
values and x the cubic Hermite-Simpson interpolant. Integrals by Simpson's rule.
"""

from __future__ import annotations

import numpy as np

from .base import Layout, Points, Transcription, checked_steps, per_interval


class HermiteSimpson(Transcription):
    """Hermite-Simpson collocation (see the module docstring): 2N + 1 points."""

    name = "hermite_simpson"
    order = 4
    description = "Hermite-Simpson collocation, dynamics at nodes and midpoints"

    def layout(self, duration: float, partitions: int, steps=None) -> Layout:
        """Nodes and midpoints, dynamics at all of them, Simpson weights."""
        is_node = np.arange(2 * partitions + 1) % 2 == 0
        dyn = np.ones(is_node.size, bool)
        if steps is None:
            t = np.linspace(0.0, duration, 2 * partitions + 1)
            h = duration / partitions
            w = np.where(is_node, h / 3, 2 * h / 3)
            w[[0, -1]] = h / 6
            return Layout(t, is_node, dyn, w, duration, partitions)
        st = checked_steps(duration, partitions, steps)
        t = self.point_times(st)
        t[-1] = duration
        return Layout(t, is_node, dyn, self.point_weights(st), duration, partitions, st)

    def point_times(self, steps: np.ndarray) -> np.ndarray:
        """Nodes and the midpoints between them, (2N + 1,)."""
        st = np.asarray(steps, float)
        nodes = np.concatenate([[0.0], np.cumsum(st)])
        out = np.empty(2 * st.size + 1)
        out[0::2], out[1::2] = nodes, nodes[:-1] + st / 2
        return out

    def point_weights(self, steps: np.ndarray) -> np.ndarray:
        """Simpson's weights: h_i / 6 at both ends of interval i, 4 h_i / 6 at its midpoint."""
        st = np.asarray(steps, float)
        w = np.zeros(2 * st.size + 1)
        w[0:-1:2] += st / 6
        w[2::2] += st / 6
        w[1::2] = 4 * st / 6
        return w

    def defects(self, layout: Layout, p: Points, steps=None) -> list:
        """Hermite midpoint and Simpson defects for q and v, (nq, partitions) each."""

        def split(x):
            return x[:, 0:-1:2], x[:, 1::2], x[:, 2::2]

        def hx(x, divisor):
            return per_interval(layout, steps, x, divisor)

        (q0, qc, q1), (v0, vc, v1), (a0, ac, a1) = split(p.q), split(p.v), split(p.a)
        return [
            ("q-midpoint", qc - (q0 + q1) / 2 - hx(v0 - v1, 8)),
            ("v-midpoint", vc - (v0 + v1) / 2 - hx(a0 - a1, 8)),
            ("q-simpson", q1 - q0 - hx(v0 + 4 * vc + v1, 6)),
            ("v-simpson", v1 - v0 - hx(a0 + 4 * ac + a1, 6)),
        ]

    def ctrl_hull(self, layout: Layout, p: Points) -> list:
        """The quadratic's middle Bernstein coefficient 2 u_c - (u_i + u_{i+1}) / 2 per interval:
        with it and the points' values in [lo, hi] the quadratic stays there (convex hull)."""
        u0, uc, u1 = p.ctrl[:, 0:-1:2], p.ctrl[:, 1::2], p.ctrl[:, 2::2]
        return [2 * uc - (u0 + u1) / 2]

    def ctrl_midpoint_ties(self, layout: Layout, p: Points) -> list:
        """u_c - (u_i + u_{i+1}) / 2 per interval: the quadratic becomes the line."""
        u0, uc, u1 = p.ctrl[:, 0:-1:2], p.ctrl[:, 1::2], p.ctrl[:, 2::2]
        return [uc - (u0 + u1) / 2]

    def segment(self, layout: Layout, p: Points, i: int, tau) -> tuple:
        """(q, v, ctrl): cubic Hermite-Simpson q and v, quadratic ctrl through 3 values."""
        s = tau / (layout.h if layout.uniform else float(layout.step_lengths[i]))
        j = 2 * i
        c0, cc, c1 = slice(j, j + 1), slice(j + 1, j + 2), slice(j + 2, j + 3)

        def cubic(x, f):
            f0, fc, f1 = f[:, c0], f[:, cc], f[:, c1]
            return (
                x[:, c0]
                + f0 * tau
                + (-3 * f0 + 4 * fc - f1) * (tau * s / 2)
                + (2 * f0 - 4 * fc + 2 * f1) * (tau * s * s / 3)
            )

        u0, uc, u1 = p.ctrl[:, c0], p.ctrl[:, cc], p.ctrl[:, c1]
        ctrl = u0 * ((2 * s - 1) * (s - 1)) + uc * (4 * s * (1 - s)) + u1 * (s * (2 * s - 1))
        return cubic(p.q, p.v), cubic(p.v, p.a), ctrl
