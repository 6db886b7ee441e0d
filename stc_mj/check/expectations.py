"""One case's expectations held against its solve, its validation and, when given, its
baseline run: a list of named outcomes, each with the limit, the value and one line saying
what missed and where.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..outcome import Verdict
from ..scenario.expect import Expectations
from ..solution import Solution
from ..testing.paths import PathDifference, compare_paths
from ..validation.replay import position_angle
from ..validation.verdict import Validation


@dataclass(frozen=True)
class Outcome:
    """One expectation checked: its name, whether it held, the limit and the value (numbers
    in the units the name says) and one line for a person."""

    name: str
    passed: bool
    limit: Any
    value: Any
    message: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (a non-finite value becomes None)."""
        d = asdict(self)
        for k in ("limit", "value"):
            if isinstance(d[k], float) and not math.isfinite(d[k]):
                d[k] = None
        return d


@dataclass(frozen=True, kw_only=True)
class BaselineTolerances:
    """How far a run may move from its baseline: every position coordinate (m), every angle
    (deg), every control as a fraction of its span, and the objective relative to the
    baseline's. Defaults: a tenth of the verdict's 1 cm and 1 deg (a change the verdict could
    not see is not a change of the motion), 1% of a control's span, 0.1% of the objective."""

    position_m: float = 1e-3
    angle_deg: float = 0.1
    ctrl_of_span: float = 0.01
    objective_rtol: float = 1e-3

    def __post_init__(self) -> None:
        for k, v in asdict(self).items():
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"baseline tolerance {k} must be a finite number >= 0 (got {v!r})")


def _bound(name: str, value: float, limit: float, unit: str, where: str = "") -> Outcome:
    ok = math.isfinite(value) and value <= limit
    at = f" {where}" if where else ""
    sign = "<=" if ok else ">"
    return Outcome(
        name, ok, limit, value, f"{name}: {value:.3g} {unit}{at} {sign} {limit:g} {unit}"
    )


def _where_global(v: Validation) -> tuple[str, str]:
    """Where the replay's position and angle deviations are largest ('at t = .. s (q3)')."""
    rep, cs = v.replay, v.coordinates
    dev = np.where(np.isfinite(rep.deviation), rep.deviation, np.inf)
    pos, _ = position_angle(cs, dev)
    where_pos = f"at t = {rep.t[int(np.argmax(pos))]:.6g} s" if cs.position else ""
    angles = np.flatnonzero(cs.is_angle)
    where_ang = ""
    if angles.size:
        k, j = np.unravel_index(int(np.argmax(np.abs(dev[:, angles]))), (len(rep.t), angles.size))
        where_ang = f"at t = {rep.t[k]:.6g} s ({cs.names[angles[j]]})"
    return where_pos, where_ang


def evaluate(e: Expectations, sol: Solution, v: Validation) -> list[Outcome]:
    """The outcomes of every expectation that does not need a baseline."""
    out = [
        Outcome(
            "status",
            sol.status.value in e.status,
            list(e.status),
            sol.status.value,
            f"status: {sol.status.value}"
            + ("" if sol.status.value in e.status else f", expected {' or '.join(e.status)}"),
        ),
        Outcome(
            "verdict",
            v.verdict.value in e.verdict,
            list(e.verdict),
            v.verdict.value,
            f"verdict: {v.verdict.value}"
            + ("" if v.verdict.value in e.verdict else f", expected {' or '.join(e.verdict)}"),
        ),
    ]
    where_pos, where_ang = _where_global(v)
    local = v.max_interval_error
    bounds = (
        ("max_position_deviation_m", v.max_base_deviation_m, "m", where_pos),
        ("max_angle_deviation_deg", v.max_angle_deviation_deg, "deg", where_ang),
        (
            "max_interval_position_error_m",
            local["base_m"],
            "m",
            f"on interval {local['base_interval']} (from t = {local['base_t_s']:.6g} s)",
        ),
        (
            "max_interval_angle_error_deg",
            local["angle_deg"],
            "deg",
            f"on interval {local['angle_interval']} (from t = {local['angle_t_s']:.6g} s)",
        ),
    )
    for name, value, unit, where in bounds:
        limit = getattr(e, name)
        if limit is not None:
            out.append(_bound(name, float(value), limit, unit, where))
    if e.min_objective is not None:
        ok = sol.objective >= e.min_objective
        out.append(
            Outcome(
                "min_objective",
                ok,
                e.min_objective,
                sol.objective,
                f"min_objective: objective {sol.objective:.6g} {'>=' if ok else '<'} "
                f"{e.min_objective:g}",
            )
        )
    if e.max_objective is not None:
        ok = math.isfinite(sol.objective) and sol.objective <= e.max_objective
        out.append(
            Outcome(
                "max_objective",
                ok,
                e.max_objective,
                sol.objective,
                f"max_objective: objective {sol.objective:.6g} {'<=' if ok else '>'} "
                f"{e.max_objective:g}",
            )
        )
    if e.max_iterations is not None:
        ok = sol.iterations <= e.max_iterations
        out.append(
            Outcome(
                "max_iterations",
                ok,
                e.max_iterations,
                sol.iterations,
                f"max_iterations: {sol.iterations} iterations {'<=' if ok else '>'} "
                f"{e.max_iterations}",
            )
        )
    if e.realisable_with_feedback is not None:
        out.append(_feedback(e.realisable_with_feedback, v))
    return out


def _feedback(expected: bool, v: Validation) -> Outcome:
    if v.verdict is Verdict.REALISABLE:
        got, how = True, "realisable open loop"
    elif v.feedback is None:
        got, how = False, "no feedback replay (not locally consistent, or diverged)"
    else:
        got = v.feedback.tracked
        how = v.feedback.summary()
    ok = got == expected
    want = "realisable open loop or with feedback" if expected else "not even with feedback"
    msg = f"realisable_with_feedback: {how}" + ("" if ok else f"; expected {want}")
    return Outcome("realisable_with_feedback", ok, expected, got, msg)


def compare_baseline(
    sol: Solution, base: Solution, tol: BaselineTolerances, e: Expectations
) -> tuple[list[Outcome], PathDifference | None]:
    """The outcomes of the run against its baseline (motion and controls at common times,
    objective, solve time ratio) and the path differences (None when not comparable)."""
    try:
        diff = compare_paths(sol, base)
    except ValueError as exc:
        return [Outcome("baseline", False, None, None, f"baseline: {exc}")], None
    out = []
    for name, unit, limit in (("m", "m", tol.position_m), ("deg", "deg", tol.angle_deg)):
        w = diff.largest(name)
        if w is not None:
            ok = w.difference <= limit
            out.append(
                Outcome(
                    f"baseline_{'position_m' if unit == 'm' else 'angle_deg'}",
                    ok,
                    limit,
                    w.difference,
                    f"baseline {'position' if unit == 'm' else 'angle'}: {w.text()} "
                    f"{'<=' if ok else '>'} {limit:g} {unit}",
                )
            )
    w = diff.largest("ctrl")
    if w is not None and w.of_span is not None:
        ok = w.of_span <= tol.ctrl_of_span
        out.append(
            Outcome(
                "baseline_ctrl_of_span",
                ok,
                tol.ctrl_of_span,
                w.of_span,
                f"baseline control: {w.text()} {'<=' if ok else '>'} "
                f"{100 * tol.ctrl_of_span:g}% of its span",
            )
        )
    scale = abs(base.objective)
    if sol.objective == base.objective:
        rel = 0.0
    else:
        rel = abs(sol.objective - base.objective) / scale if scale > 0 else math.inf
    ok = rel <= tol.objective_rtol
    out.append(
        Outcome(
            "baseline_objective_rtol",
            ok,
            tol.objective_rtol,
            rel,
            f"baseline objective: {sol.objective:.6g} against {base.objective:.6g}, relative "
            f"difference {rel:.3g} {'<=' if ok else '>'} {tol.objective_rtol:g}",
        )
    )
    if e.max_solve_time_ratio is not None:
        ratio = sol.solve_seconds / base.solve_seconds if base.solve_seconds > 0 else math.inf
        ok = ratio <= e.max_solve_time_ratio
        out.append(
            Outcome(
                "max_solve_time_ratio",
                ok,
                e.max_solve_time_ratio,
                ratio,
                f"max_solve_time_ratio: {sol.solve_seconds:.3g} s against the baseline's "
                f"{base.solve_seconds:.3g} s, ratio {ratio:.3g} {'<=' if ok else '>'} "
                f"{e.max_solve_time_ratio:g}",
            )
        )
    return out, diff
