"""Assertions for test suites: is a motion realisable, are two motions the same motion.

Each raises AssertionError with a message that says where (time, coordinate or interval) and
by how much, so that a failing CI job tells what moved without opening the run folder.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

import numpy as np

from ..outcome import Verdict
from ..solution import Solution
from ..validation.replay import position_angle
from ..validation.verdict import Thresholds, Validation, validate
from .paths import PathDifference, compare_paths, timed_path


def _solution(x: Any) -> Solution:
    if isinstance(x, Solution):
        return x
    if isinstance(x, (str, os.PathLike)):
        from ..runs import load_run

        return load_run(os.fspath(x))
    raise TypeError(f"expected a Solution, a Validation or a run folder, got {type(x).__name__}")


def where_deviations(v: Validation) -> list[str]:
    """Sentences locating the replay's largest deviations and the largest single-interval
    errors against the validation's thresholds (positions in m, angles in deg)."""
    th, rep, cs = v.thresholds, v.replay, v.coordinates
    dev = np.where(np.isfinite(rep.deviation), rep.deviation, np.inf)
    pos, ang = position_angle(cs, dev)
    out = []
    if cs.position:
        k = int(np.argmax(pos))
        out.append(
            f"largest position deviation {pos[k]:.3g} m at t = {rep.t[k]:.6g} s "
            f"(limit {th.max_base_deviation_m:g} m)"
        )
    angles = np.flatnonzero(cs.is_angle)
    if angles.size:
        k, j = np.unravel_index(int(np.argmax(np.abs(dev[:, angles]))), (len(rep.t), angles.size))
        out.append(
            f"largest angle deviation {ang[k]:.3g} deg in {cs.names[angles[j]]} at "
            f"t = {rep.t[k]:.6g} s (limit {th.max_angle_deviation_deg:g} deg)"
        )
    local = v.max_interval_error
    out.append(
        f"largest one-interval error {local['base_m']:.3g} m on interval "
        f"{local['base_interval']} (from t = {local['base_t_s']:.6g} s; limit "
        f"{th.max_interval_base_error_m:g} m) and {local['angle_deg']:.3g} deg on interval "
        f"{local['angle_interval']} (from t = {local['angle_t_s']:.6g} s; limit "
        f"{th.max_interval_angle_error_deg:g} deg)"
    )
    return out


def assert_realisable(
    run_or_solution: Any,
    *,
    with_feedback: bool = False,
    timestep: float | None = None,
    **thresholds: float,
) -> Validation:
    """Judge a Solution or run folder (or take a Validation as it is) and raise AssertionError
    unless the verdict is realisable; returns the Validation.

    thresholds: any Thresholds field (max_base_deviation_m, max_angle_deviation_deg,
    max_interval_base_error_m, max_interval_angle_error_deg, max_omega_h); the rest keep their
    defaults. with_feedback: a plan that is realisable only with LQR feedback passes too.
    timestep: the replay's physics step (s; None: chosen by the judge).
    """
    if isinstance(run_or_solution, Validation):
        if thresholds or timestep is not None:
            raise TypeError(
                "a Validation was judged with its own thresholds and step; pass the Solution "
                "to judge it with others"
            )
        v, name = run_or_solution, "the motion"
    else:
        names = {f.name for f in dataclasses.fields(Thresholds)}
        unknown = sorted(set(thresholds) - names)
        if unknown:
            raise TypeError(
                f"unknown threshold(s) {', '.join(unknown)}; accepted: {', '.join(sorted(names))}"
            )
        sol = _solution(run_or_solution)
        v = validate(sol, thresholds=Thresholds(**thresholds), timestep=timestep)
        name = f"{sol.problem.name!r} ({sol.status.value})"
    if v.verdict is Verdict.REALISABLE:
        return v
    if with_feedback and v.feedback is not None and v.feedback.tracked:
        return v
    parts = [f"{name} is {v.verdict.value}"] + where_deviations(v)
    parts += [f"reason: {r}" for r in v.reasons]
    raise AssertionError("; ".join(parts))


def assert_paths_close(
    a: Any,
    b: Any,
    *,
    position_m: float = 0.01,
    angle_deg: float = 1.0,
    ctrl_of_span: float | None = None,
) -> PathDifference:
    """Raise AssertionError unless two motions agree at their common times; returns the
    differences.

    a, b: a Solution or run folder (its plan, read between points with its transcription's
    interpolant) or a Validation (MuJoCo's replay, linear between physics steps): optimised
    against simulated, or a run against its baseline. Every position coordinate must agree to
    position_m (m) and every angle to angle_deg (deg) (defaults: the verdict's 1 cm and 1 deg);
    ctrl_of_span, when given, bounds every control's difference as a fraction of its span.
    """
    for what, tol in (("position_m", position_m), ("angle_deg", angle_deg)):
        if not tol > 0:
            raise ValueError(f"{what} must be > 0 (got {tol!r})")
    pa, pb = timed_path(a), timed_path(b)
    if pa.label == pb.label:
        pa, pb = (
            dataclasses.replace(pa, label=f"a: {pa.label}"),
            dataclasses.replace(pb, label=f"b: {pb.label}"),
        )
    try:
        diff = compare_paths(pa, pb)
    except ValueError as exc:
        raise AssertionError(str(exc)) from None
    limits = {"m": position_m, "deg": angle_deg}
    missed = [
        f"{w.text()} > {limits[w.unit]:g} {w.unit}"
        for w in diff.coordinates
        if not w.difference <= limits[w.unit]
    ]
    if ctrl_of_span is not None:
        if not diff.controls:
            raise AssertionError(f"controls not compared: {pa.label} or {pb.label} has none")
        missed += [
            f"{w.text()} > {100 * ctrl_of_span:g}% of its span"
            for w in diff.controls
            if not (w.of_span or 0.0) <= ctrl_of_span
        ]
    if missed:
        raise AssertionError(
            f"paths differ (a = {pa.label}, b = {pb.label}, {diff.samples} common times): "
            + "; ".join(missed)
        )
    return diff
