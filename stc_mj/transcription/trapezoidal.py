"""Trapezoidal collocation: q, v, a, ctrl at the N + 1 nodes; dynamics at every node.

Defects on every interval [t_i, t_i + h]:
    q_{i+1} - q_i = h/2 (v_i + v_{i+1}),    v_{i+1} - v_i = h/2 (a_i + a_{i+1}).
Between nodes ctrl and a are linear; q and v are the quadratics whose derivative is the linear
interpolant of v and a respectively (the scheme's own interpolant). Integrals by the trapezoid rule.
"""

from __future__ import annotations

import numpy as np

from .base import Layout, Points, Transcription, checked_steps, per_interval, uniform_nodes


class Trapezoidal(Transcription):
    """Trapezoidal collocation (see the module docstring): N + 1 nodes."""

    name = "trapezoidal"
    order = 2
    description = "trapezoidal collocation, dynamics at the nodes"

    def layout(self, duration: float, partitions: int, steps=None) -> Layout:
        """The nodes, dynamics at all of them, trapezoid weights."""
        if steps is not None:
            st = checked_steps(duration, partitions, steps)
            t = self.point_times(st)
            t[-1] = duration
            ones = np.ones(t.size, bool)
            return Layout(t, ones, ones, self.point_weights(st), duration, partitions, st)
        t = uniform_nodes(duration, partitions)
        h = duration / partitions
        w = np.full(t.size, h)
        w[[0, -1]] = h / 2
        ones = np.ones(t.size, bool)
        return Layout(t, ones, ones, w, duration, partitions)

    def defects(self, layout: Layout, p: Points, steps=None) -> list:
        """Trapezoid-rule defects for q and v, (nq, partitions) each."""

        def hx(x):
            return per_interval(layout, steps, x, 2)

        return [
            ("q-defect", p.q[:, 1:] - p.q[:, :-1] - hx(p.v[:, :-1] + p.v[:, 1:])),
            ("v-defect", p.v[:, 1:] - p.v[:, :-1] - hx(p.a[:, :-1] + p.a[:, 1:])),
        ]

    def segment(self, layout: Layout, p: Points, i: int, tau) -> tuple:
        """(q, v, ctrl): quadratic q and v, linear ctrl."""
        s = tau / (layout.h if layout.uniform else float(layout.step_lengths[i]))
        c = slice(i, i + 1)
        n = slice(i + 1, i + 2)
        q0, v0, a0, u0 = p.q[:, c], p.v[:, c], p.a[:, c], p.ctrl[:, c]
        v1, a1, u1 = p.v[:, n], p.a[:, n], p.ctrl[:, n]
        q = q0 + v0 * tau + (v1 - v0) * (tau * s / 2)
        v = v0 + a0 * tau + (a1 - a0) * (tau * s / 2)
        return q, v, u0 + (u1 - u0) * s
