"""Two motions compared at common times: a plan (read between points with its transcription's
own interpolant), MuJoCo's replay of it (linear between physics steps), or a run folder.

Values are the model's coordinates (`Model.coordinates`: the lamp's thesis coordinates, any
other model's joints), positions in metres and angles in degrees; controls in their own units,
their differences also as a fraction of the control's span (its bounds, or where unbounded the
range the two paths cover).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..solution import Solution
from ..transcription import get_transcription
from ..validation.verdict import Validation

END_TOLERANCE_S = 1e-9  # two motions whose ends differ by more do not span the same times


@dataclass(frozen=True, eq=False)
class TimedPath:
    """A motion as a person compares it: coordinates (k, nq) at increasing times t (k,) s.

    ctrl (k, nu) or None (a replay: its controls are the plan's by construction); sample(times)
    evaluates both at any times in [0, t[-1]].
    """

    label: str
    t: np.ndarray
    names: tuple[str, ...]
    is_angle: np.ndarray  # (nq,) bool
    actuators: tuple[str, ...]
    ctrl_lower: np.ndarray  # (nu,) the controls' bounds (may be infinite)
    ctrl_upper: np.ndarray
    solution: Solution | None  # a plan: sampled with its transcription's interpolant
    values: np.ndarray | None  # a replay: coordinates at t, joined linearly

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(coordinates (k, nq) in m and deg, controls (k, nu) or None) at times (k,) s."""
        if self.solution is not None:
            sol = self.solution
            tr = get_transcription(sol.options.transcription)
            layout = sol.layout
            q, _, ctrl = tr.sample(layout, sol.trajectory.points(), times)
            return sol.model.coordinates.from_qpos(q), ctrl
        assert self.values is not None
        cols = [np.interp(times, self.t, c) for c in self.values.T]
        return np.column_stack(cols) if cols else np.zeros((times.size, 0)), None


def timed_path(x: Any, label: str | None = None) -> TimedPath:
    """A Solution (its plan), a Validation (MuJoCo's replay) or a run folder (its plan)."""
    if isinstance(x, (str, os.PathLike)):
        from ..runs import load_run

        return timed_path(load_run(os.fspath(x)), label or f"run {os.fspath(x)}")
    if isinstance(x, Solution):
        cs = x.model.coordinates
        return TimedPath(
            label=label
            or f"plan {x.problem.name!r} ({x.options.transcription}, N={x.options.partitions})",
            t=np.asarray(x.trajectory.t, float),
            names=cs.names,
            is_angle=np.asarray(cs.is_angle, bool),
            actuators=tuple(x.model.actuator_names),
            ctrl_lower=np.array(x.problem.ctrl_lower, float),
            ctrl_upper=np.array(x.problem.ctrl_upper, float),
            solution=x,
            values=None,
        )
    if isinstance(x, Validation):
        cs = x.coordinates
        nu = x.replay.ctrl.shape[1] if x.replay.ctrl.ndim == 2 else 0
        return TimedPath(
            label=label or "MuJoCo replay",
            t=np.asarray(x.replay.t, float),
            names=cs.names,
            is_angle=np.asarray(cs.is_angle, bool),
            actuators=tuple(f"ctrl{j}" for j in range(nu)),
            ctrl_lower=np.full(nu, -math.inf),
            ctrl_upper=np.full(nu, math.inf),
            solution=None,
            values=np.asarray(x.replay.simulated, float),
        )
    raise TypeError(f"expected a Solution, a Validation or a run folder, got {type(x).__name__}")


@dataclass(frozen=True)
class Worst:
    """The largest difference of one coordinate or control: where (t, s), how much, the values."""

    name: str
    unit: str  # "m", "deg" or "ctrl"
    t: float
    difference: float  # |a - b| in unit (inf where a value is not finite)
    a: float
    b: float
    of_span: float | None = None  # controls: difference / the control's span

    def text(self) -> str:
        """'q3 at t = 1.25 s: 0.53 deg (a 45.1, b 45.63)'."""
        extra = "" if self.of_span is None else f", {100 * self.of_span:.3g}% of its span"
        unit = "" if self.unit == "ctrl" else f" {self.unit}"
        return (
            f"{self.name} at t = {self.t:.6g} s: {self.difference:.3g}{unit}{extra} "
            f"(a {self.a:.6g}, b {self.b:.6g})"
        )


@dataclass(frozen=True)
class PathDifference:
    """Two paths at their common times: the worst difference of every coordinate and control."""

    a: str
    b: str
    samples: int
    coordinates: tuple[Worst, ...]
    controls: tuple[Worst, ...]  # empty when either path has no controls

    def largest(self, unit: str) -> Worst | None:
        """The worst of the coordinates in unit ("m", "deg"), or of the controls ("ctrl", by
        fraction of span)."""
        pool = self.controls if unit == "ctrl" else [w for w in self.coordinates if w.unit == unit]
        if not pool:
            return None
        return max(pool, key=lambda w: (w.of_span or 0.0) if unit == "ctrl" else w.difference)

    @property
    def max_position_m(self) -> float:
        """The largest difference of any position coordinate, m (0 without any)."""
        w = self.largest("m")
        return 0.0 if w is None else w.difference

    @property
    def max_angle_deg(self) -> float:
        """The largest difference of any angle coordinate, deg (0 without any)."""
        w = self.largest("deg")
        return 0.0 if w is None else w.difference

    @property
    def max_ctrl_of_span(self) -> float | None:
        """The largest control difference as a fraction of its span (None: not compared)."""
        w = self.largest("ctrl")
        return None if w is None else w.of_span

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the maxima and, for each coordinate and control, its worst point."""

        def row(w: Worst) -> dict[str, Any]:
            d = {"t_s": w.t, "difference": _finite_or_none(w.difference), "unit": w.unit}
            return d | ({} if w.of_span is None else {"of_span": _finite_or_none(w.of_span)})

        return {
            "a": self.a,
            "b": self.b,
            "samples": self.samples,
            "max_position_m": _finite_or_none(self.max_position_m),
            "max_angle_deg": _finite_or_none(self.max_angle_deg),
            "max_ctrl_of_span": None
            if self.max_ctrl_of_span is None
            else _finite_or_none(self.max_ctrl_of_span),
            "coordinates": {w.name: row(w) for w in self.coordinates},
            "controls": {w.name: row(w) for w in self.controls},
        }


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def common_times(a: TimedPath, b: TimedPath) -> np.ndarray:
    """Every time either path has a point (nodes, midpoints or physics steps), once each."""
    end_a, end_b = float(a.t[-1]), float(b.t[-1])
    if abs(end_a - end_b) > END_TOLERANCE_S:
        raise ValueError(f"{a.label} lasts {end_a:g} s and {b.label} {end_b:g} s: not comparable")
    times = np.union1d(a.t, b.t)
    times = times[(times >= 0.0) & (times <= min(end_a, end_b))]
    # Times closer than a nanosecond are one time (a mesh and a replay meet at the nodes).
    keep = np.concatenate([[True], np.diff(times) > END_TOLERANCE_S])
    return times[keep]


def _worst(name, unit, times, va, vb, span=None) -> Worst:
    diff = np.abs(va - vb)
    diff = np.where(np.isfinite(diff), diff, math.inf)
    k = int(np.argmax(diff))
    of_span = None if span is None else float(diff[k] / span) if span > 0 else math.inf
    if span is not None and span > 0 and diff[k] == 0:
        of_span = 0.0
    return Worst(name, unit, float(times[k]), float(diff[k]), float(va[k]), float(vb[k]), of_span)


def compare_paths(a: Any, b: Any) -> PathDifference:
    """The worst difference of every coordinate (and control, when both are plans of the same
    actuators) between two motions, sampled at their common times."""
    pa = a if isinstance(a, TimedPath) else timed_path(a, None)
    pb = b if isinstance(b, TimedPath) else timed_path(b, None)
    if pa.names != pb.names:
        raise ValueError(
            f"{pa.label} has coordinates {', '.join(pa.names)} and {pb.label} "
            f"{', '.join(pb.names)}: not the same model"
        )
    times = common_times(pa, pb)
    xa, ua = pa.sample(times)
    xb, ub = pb.sample(times)
    coords = tuple(
        _worst(n, "deg" if ang else "m", times, xa[:, k], xb[:, k])
        for k, (n, ang) in enumerate(zip(pa.names, pa.is_angle, strict=True))
    )
    controls: tuple[Worst, ...] = ()
    if ua is not None and ub is not None and pa.actuators == pb.actuators:
        lo = np.maximum(pa.ctrl_lower, pb.ctrl_lower)
        hi = np.minimum(pa.ctrl_upper, pb.ctrl_upper)
        both = np.vstack([ua, ub])
        own = np.ptp(both, axis=0) if both.size else np.zeros(lo.size)
        span = np.where(np.isfinite(hi - lo), hi - lo, own)
        controls = tuple(
            _worst(n, "ctrl", times, ua[:, j], ub[:, j], float(span[j]))
            for j, n in enumerate(pa.actuators)
        )
    return PathDifference(pa.label, pb.label, int(times.size), coords, controls)
