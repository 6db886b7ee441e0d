"""The contract every transcription fulfils.

A transcription turns the continuous motion on [0, T] into finitely many points in time (nodes, and
for some schemes interval midpoints), says which quantities at those points are decision variables,
which equalities tie neighbouring points together (defects), where the equations of motion are
enforced, how integrals are approximated, and how the motion reads between points. Shapes follow
MuJoCo's order: q (nq, npts), v and a (nv, npts), ctrl (nu, npts); time in seconds.

To add a transcription: subclass `Transcription`, implement the four methods so that they work on
numpy arrays and CasADi MX alike where noted, and register it in `transcription/__init__.py`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar, cast

import casadi as ca
import numpy as np


@dataclass(frozen=True, eq=False)
class Layout:
    """The points of a uniform mesh with `partitions` intervals of length h on [0, duration]."""

    t: np.ndarray  # (npts,) time of every point, increasing
    is_node: np.ndarray  # (npts,) bool: an interval boundary (else an interior collocation point)
    dynamics: np.ndarray  # (npts,) bool: the equations of motion are enforced here
    weights: np.ndarray  # (npts,) quadrature weights: integral of f ~ sum(weights * f(t))
    duration: float
    partitions: int

    @property
    def h(self) -> float:
        """Interval length, s."""
        return self.duration / self.partitions

    @property
    def npts(self) -> int:
        """Number of points (nodes and interior collocation points)."""
        return len(self.t)


@dataclass(frozen=True, eq=False)
class Points:
    """q, v, a, ctrl at every point of a layout (numpy arrays or CasADi expressions)."""

    q: Any
    v: Any
    a: Any
    ctrl: Any


@dataclass(frozen=True, eq=False)
class Decision:
    """The decision vector w and the point values as expressions of it.

    blocks names, in order, the (n, npts) arrays whose column-major vectorisations make up w, each
    one of 'q', 'v', 'a', 'ctrl'.
    """

    w: ca.MX
    points: Points
    blocks: tuple[str, ...]


def uniform_nodes(duration: float, partitions: int) -> np.ndarray:
    """The partitions + 1 equally spaced node times (s) on [0, duration]."""
    return np.linspace(0.0, duration, partitions + 1)


class Transcription(ABC):
    """One discretisation scheme. Instances hold no state."""

    name: ClassVar[str]
    order: ClassVar[int]  # expected order of the local error under mesh refinement
    description: ClassVar[str]

    @abstractmethod
    def layout(self, duration: float, partitions: int) -> Layout:
        """The points of the mesh."""

    def decision(self, layout: Layout, nq: int, nu: int) -> Decision:
        """Decision variables; by default q, v, a and ctrl at every point."""
        n = layout.npts
        q, v, a, u = (
            ca.MX.sym(s, k, n) for s, k in (("q", nq), ("v", nq), ("a", nq), ("ctrl", nu))
        )
        w = ca.vertcat(*(ca.vec(x) for x in (q, v, a, u)))
        return Decision(w=w, points=Points(q, v, a, u), blocks=("q", "v", "a", "ctrl"))

    @abstractmethod
    def defects(self, layout: Layout, p: Points) -> list[tuple[str, Any]]:
        """Equalities (name, (n, partitions) expression) that must vanish, one column a interval."""

    def ctrl_hull(self, layout: Layout, p: Points) -> list:
        """Expressions (nu, k) that, kept within the control bounds together with the points'
        own controls, keep the control interpolant within them everywhere; [] when the
        interpolant cannot leave the range of its points (piecewise linear or constant)."""
        return []

    def ctrl_midpoint_ties(self, layout: Layout, p: Points) -> list:
        """Expressions (nu, k) that vanish when every interior point's control is the linear
        interpolant of its interval's end controls; [] for schemes with controls at nodes only."""
        return []

    @abstractmethod
    def segment(self, layout: Layout, p: Points, i: int, tau: Any) -> tuple[Any, Any, Any]:
        """(q, v, ctrl) at t_i + tau on interval i, as the scheme assumes between points.

        Columns are taken as x[:, j:j+1]; tau is a float (CasADi use) or a (1, k) array, so the
        result is (n, 1) or (n, k). Written with arithmetic only: works on numpy and CasADi.
        """

    def interpolate(self, layout: Layout, p: Points, t: float) -> tuple[Any, Any, Any]:
        """(q, v, ctrl) at time t: (n,) numpy arrays, or CasADi column expressions."""
        i, tau = interval_of(layout, t)
        out = self.segment(layout, p, i, tau)
        if isinstance(p.q, np.ndarray):
            return cast(tuple[Any, Any, Any], tuple(np.asarray(x, float).ravel() for x in out))
        return out

    def sample(self, layout: Layout, p: Points, times: np.ndarray) -> tuple[np.ndarray, ...]:
        """(q, v, ctrl) at many times, each (len(times), n); numpy point values only."""
        times = np.asarray(times, float)
        if times.size and (times.min() < -1e-12 or times.max() > layout.duration + 1e-12):
            raise ValueError(f"sample times outside [0, {layout.duration}] s")
        idx = np.clip(np.floor(times / layout.h + 1e-9).astype(int), 0, layout.partitions - 1)
        rows = [p.q.shape[0], p.v.shape[0], p.ctrl.shape[0]]
        out = [np.empty((times.size, r)) for r in rows]
        for i in np.unique(idx):
            sel = idx == i
            tau = (times[sel] - i * layout.h)[None, :]
            for o, x in zip(out, self.segment(layout, p, int(i), tau), strict=True):
                o[sel] = np.asarray(x).T
        return tuple(out)

    def pack(self, layout: Layout, p: Points) -> np.ndarray:
        """The numeric decision vector holding the values p (numpy arrays)."""
        d = self.decision(layout, p.q.shape[0], p.ctrl.shape[0])
        return np.concatenate([np.asarray(getattr(p, b)).ravel(order="F") for b in d.blocks])


def interval_of(layout: Layout, t: float) -> tuple[int, float]:
    """Index i of the interval holding t (the last one for t = duration) and tau = t - t_i."""
    if not -1e-12 <= t <= layout.duration + 1e-12:
        raise ValueError(f"time {t} s is outside the motion's span [0, {layout.duration}] s")
    i = min(int(np.floor(t / layout.h + 1e-9)), layout.partitions - 1)
    return max(i, 0), t - i * layout.h
