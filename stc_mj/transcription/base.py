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
    """The points of a mesh with `partitions` intervals on [0, duration]: uniform (every step
    duration / partitions), or with the steps given (free phase durations: one step length per
    phase)."""

    t: np.ndarray  # (npts,) time of every point, increasing
    is_node: np.ndarray  # (npts,) bool: an interval boundary (else an interior collocation point)
    dynamics: np.ndarray  # (npts,) bool: the equations of motion are enforced here
    weights: np.ndarray  # (npts,) quadrature weights: integral of f ~ sum(weights * f(t))
    duration: float
    partitions: int
    steps: np.ndarray | None = None  # (partitions,) interval lengths, s; None: uniform

    def __post_init__(self) -> None:
        if self.steps is None:
            object.__setattr__(
                self, "steps", np.full(self.partitions, self.duration / self.partitions)
            )

    @property
    def step_lengths(self) -> np.ndarray:
        """(partitions,) the interval lengths, s."""
        return cast(np.ndarray, self.steps)

    @property
    def uniform(self) -> bool:
        """Every interval has the same length."""
        return bool(np.ptp(self.step_lengths) <= 1e-12 * max(self.duration, 1.0))

    @property
    def h(self) -> float:
        """Interval length, s (a uniform mesh's; ValueError for a mesh of unequal steps)."""
        if not self.uniform:
            raise ValueError(
                "this mesh's intervals differ in length (free phase durations): use its steps"
            )
        return self.duration / self.partitions

    @property
    def nodes(self) -> np.ndarray:
        """(partitions + 1,) the node times, s."""
        return self.t[self.is_node]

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
    # impacts (numpy values only): at the points pre_at, the velocity and acceleration before
    # the impact, (nv, len(pre_at)) each; the interval that ends there integrates them
    pre_at: tuple[int, ...] = ()
    pre_v: Any = None
    pre_a: Any = None

    def before(self) -> Points:
        """The points with the pre-impact values in place at pre_at (self without impacts)."""
        if not self.pre_at:
            return self
        v, a = np.array(self.v, float), np.array(self.a, float)
        v[:, list(self.pre_at)] = self.pre_v
        a[:, list(self.pre_at)] = self.pre_a
        return Points(self.q, v, a, self.ctrl)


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
    def layout(self, duration: float, partitions: int, steps: np.ndarray | None = None) -> Layout:
        """The points of the mesh; steps: (partitions,) interval lengths summing to duration
        (None: uniform)."""

    def point_times(self, steps: np.ndarray) -> np.ndarray:
        """The points' times (npts,) for interval lengths steps (partitions,), s: linear in
        steps. The default: the nodes only."""
        return np.concatenate([[0.0], np.cumsum(np.asarray(steps, float))])

    def point_weights(self, steps: np.ndarray) -> np.ndarray:
        """The quadrature weights (npts,) for interval lengths steps, s: linear in steps. The
        default: the trapezoid rule on the nodes, (h_{i-1} + h_i) / 2."""
        st = np.asarray(steps, float)
        return np.concatenate([[st[0] / 2], (st[:-1] + st[1:]) / 2, [st[-1] / 2]])

    def step_matrices(self, partitions: int) -> tuple[np.ndarray, np.ndarray]:
        """(d times / d steps, d weights / d steps), each (npts, partitions): point_times and
        point_weights are linear in the steps, so these give them for symbolic steps."""
        eye = np.eye(partitions)
        times = np.column_stack([self.point_times(e) for e in eye])
        weights = np.column_stack([self.point_weights(e) for e in eye])
        return times, weights

    def decision(self, layout: Layout, nq: int, nu: int) -> Decision:
        """Decision variables; by default q, v, a and ctrl at every point."""
        n = layout.npts
        q, v, a, u = (
            ca.MX.sym(s, k, n) for s, k in (("q", nq), ("v", nq), ("a", nq), ("ctrl", nu))
        )
        w = ca.vertcat(*(ca.vec(x) for x in (q, v, a, u)))
        return Decision(w=w, points=Points(q, v, a, u), blocks=("q", "v", "a", "ctrl"))

    @abstractmethod
    def defects(self, layout: Layout, p: Points, steps=None) -> list[tuple[str, Any]]:
        """Equalities (name, (n, partitions) expression) that must vanish, one column a interval.

        steps: the interval lengths as CasADi expressions (free phase durations); None: the
        layout's own."""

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
        idx, starts = intervals_holding(layout, times)
        rows = [p.q.shape[0], p.v.shape[0], p.ctrl.shape[0]]
        out = [np.empty((times.size, r)) for r in rows]
        ends = np.flatnonzero(layout.is_node)[1:]  # the point where every interval ends
        before = p.before()
        for i in np.unique(idx):
            sel = idx == i
            tau = (times[sel] - starts[sel])[None, :]
            own = before if int(ends[i]) in p.pre_at else p  # an interval ending at an impact
            for o, x in zip(out, self.segment(layout, own, int(i), tau), strict=True):
                o[sel] = np.asarray(x).T
        return tuple(out)

    def pack(self, layout: Layout, p: Points) -> np.ndarray:
        """The numeric decision vector holding the values p (numpy arrays)."""
        d = self.decision(layout, p.q.shape[0], p.ctrl.shape[0])
        return np.concatenate([np.asarray(getattr(p, b)).ravel(order="F") for b in d.blocks])


def intervals_holding(layout: Layout, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(index of the interval holding each time (the last one for t = duration), that
    interval's start time, s), arrays like times."""
    if layout.uniform:
        idx = np.floor(times / layout.h + 1e-9).astype(int)
    else:
        idx = np.searchsorted(layout.nodes, times + 1e-9 * layout.duration, side="right") - 1
    idx = np.clip(idx, 0, layout.partitions - 1)
    return idx, (idx * layout.h if layout.uniform else layout.nodes[idx])


def interval_of(layout: Layout, t: float) -> tuple[int, float]:
    """Index i of the interval holding t (the last one for t = duration) and tau = t - t_i."""
    if not -1e-12 <= t <= layout.duration + 1e-12:
        raise ValueError(f"time {t} s is outside the motion's span [0, {layout.duration}] s")
    idx, start = intervals_holding(layout, np.array([t], float))
    return int(idx[0]), t - float(start[0])


def checked_steps(duration: float, partitions: int, steps) -> np.ndarray:
    """steps as a (partitions,) float array of positive lengths summing to duration."""
    st = np.asarray(steps, float).ravel()
    if st.shape != (partitions,) or not np.all(st > 0) or not np.all(np.isfinite(st)):
        raise ValueError(f"steps must be {partitions} positive interval lengths (got {st.shape})")
    if abs(st.sum() - duration) > 1e-9 * max(duration, 1.0):
        raise ValueError(f"the steps add up to {st.sum():.9g} s, not the duration {duration:.9g} s")
    return st


def per_interval(layout: Layout, steps: Any, x: Any, divisor: float = 1.0) -> Any:
    """x (n, partitions) scaled column-wise by the interval lengths over divisor: by the scalar
    h / divisor on a uniform mesh when steps is None (bit for bit as before free durations),
    else by steps / divisor (steps a CasADi row or column, or numpy)."""
    if steps is None:
        if layout.uniform:
            return layout.h / divisor * x
        steps = layout.step_lengths
    if isinstance(steps, (ca.MX, ca.SX)) or isinstance(x, (ca.MX, ca.SX)):
        row: Any = ca.reshape(steps, 1, layout.partitions)
        return ca.repmat(row / divisor, x.shape[0], 1) * x
    return (np.asarray(steps, float).reshape(1, -1) / divisor) * x
