"""Hermite-Simpson collocation (separated form): values at nodes and interval midpoints.

With x = (q, v) and f = (v, a), on every interval with midpoint c:
    x_c = (x_i + x_{i+1}) / 2 + h/8 (f_i - f_{i+1})          (Hermite interpolation)
    x_{i+1} - x_i = h/6 (f_i + 4 f_c + f_{i+1})               (Simpson quadrature)
The dynamics hold at nodes and midpoints. Between points ctrl is the quadratic through its three
values and x the cubic Hermite-Simpson interpolant. Integrals by Simpson's rule.
"""

from __future__ import annotations

import numpy as np

from .base import Layout, Points, Transcription


class HermiteSimpson(Transcription):
    """Hermite-Simpson collocation (see the module docstring): 2N + 1 points."""

    name = "hermite_simpson"
    order = 4
    description = "Hermite-Simpson collocation, dynamics at nodes and midpoints"

    def layout(self, duration: float, partitions: int) -> Layout:
        """Nodes and midpoints, dynamics at all of them, Simpson weights."""
        t = np.linspace(0.0, duration, 2 * partitions + 1)
        h = duration / partitions
        is_node = np.arange(t.size) % 2 == 0
        w = np.where(is_node, h / 3, 2 * h / 3)
        w[[0, -1]] = h / 6
        return Layout(t, is_node, np.ones(t.size, bool), w, duration, partitions)

    def defects(self, layout: Layout, p: Points) -> list:
        """Hermite midpoint and Simpson defects for q and v, (nq, partitions) each."""
        h = layout.h

        def split(x):
            return x[:, 0:-1:2], x[:, 1::2], x[:, 2::2]

        (q0, qc, q1), (v0, vc, v1), (a0, ac, a1) = split(p.q), split(p.v), split(p.a)
        return [
            ("q-midpoint", qc - (q0 + q1) / 2 - h / 8 * (v0 - v1)),
            ("v-midpoint", vc - (v0 + v1) / 2 - h / 8 * (a0 - a1)),
            ("q-simpson", q1 - q0 - h / 6 * (v0 + 4 * vc + v1)),
            ("v-simpson", v1 - v0 - h / 6 * (a0 + 4 * ac + a1)),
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
        s = tau / layout.h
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
