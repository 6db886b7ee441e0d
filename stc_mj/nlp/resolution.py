"""Mesh-resolution bounds: the stiffest spring a mesh step can represent.

A spring of stiffness k on a joint of effective inertia I has natural frequency omega =
sqrt(k / I); a mesh of step h resolves it while omega h stays below a bound (default 0.25 rad),
so k <= I_min (bound / h)^2, with I_min the joint's smallest effective inertia 1/(M^-1)_jj over
poses. These are properties of the mesh, not of the spring: a finer mesh allows stiffer springs.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..model import Model, inverse_mass_diagonal


def _inertia_coordinates(m: mujoco.MjModel) -> list[int]:
    """The qpos entries the inertia depends on (probed at random poses): a free base's
    translations and rotation, and a fixed base's first hinge, drop out."""
    rng = np.random.default_rng(0)
    q = rng.uniform(-2, 2, (3, m.nq))
    base = inverse_mass_diagonal(m, q)
    keep = []
    for k in range(m.nq):
        qk = q.copy()
        qk[:, k] += 0.3
        if np.abs(inverse_mass_diagonal(m, qk) - base).max() > 1e-9 * np.abs(base).max():
            keep.append(k)
    return keep


def min_effective_inertia(m: mujoco.MjModel, dofs: list[int]) -> np.ndarray:
    """Smallest 1/(M^-1)_jj over poses for each dof j (kg.m^2 or kg): a grid of 73 values per
    coordinate the inertia depends on (hinges over a turn, slides over their range or +-1 m)
    when there are at most two, else 4000 random poses."""
    vary = _inertia_coordinates(m)
    spans = []
    for k in vary:
        j = int(np.flatnonzero(m.jnt_qposadr == k)[0])
        if m.jnt_limited[j]:
            spans.append(tuple(m.jnt_range[j]))
        elif int(m.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_HINGE):
            spans.append((-np.pi, np.pi))
        else:
            spans.append((-1.0, 1.0))
    if len(vary) <= 2:
        grids = [np.linspace(lo, hi, 73) for lo, hi in spans]
        mesh = np.meshgrid(*grids, indexing="ij")
        values = np.column_stack([x.ravel() for x in mesh]) if vary else np.zeros((1, 0))
    else:
        rng = np.random.default_rng(0)
        values = np.column_stack([rng.uniform(lo, hi, 4000) for lo, hi in spans])
    q = np.zeros((values.shape[0], m.nq))
    q[:, vary] = values
    return 1.0 / inverse_mass_diagonal(m, q)[:, dofs].max(axis=0)


def resolution_ctrl_bounds(
    model: Model, ctrl_upper: tuple[float, ...], omega_h: float | None, h: float
) -> np.ndarray:
    """(nu,) upper bound on each control: ctrl_upper, lowered for every spring-like actuator so
    that its omega * h <= omega_h at step h s (None: no bound). Actuators whose force does not
    fall with their length are left alone."""
    upper = np.array(ctrl_upper, float)
    m = model.mj
    k_per_ctrl = model.stiffness_per_ctrl  # joint stiffness per unit ctrl, N.m/rad
    springs = np.flatnonzero(k_per_ctrl > 0)
    if omega_h is None or not springs.size:
        return upper
    dofs = tuple(int(m.jnt_dofadr[m.actuator_trnid[j, 0]]) for j in springs)
    inertia = model.min_effective_inertia(dofs)
    for i, j in enumerate(springs):
        k_max = inertia[i] * (omega_h / h) ** 2
        upper[j] = min(upper[j], k_max / k_per_ctrl[j])
    return upper


def resolved_ctrl_upper(problem, partitions: int) -> np.ndarray:
    """The controls' upper bounds a solve with `partitions` intervals uses: the problem's,
    lowered by the resolution bound stated for problem.resolution_h(partitions)."""
    return resolution_ctrl_bounds(
        problem.model,
        problem.ctrl_upper,
        problem.max_stiffness_omega_h,
        problem.resolution_h(partitions),
    )


# A control within this share of its span from a bound counts as on it: IPOPT's interior point
# stops short of an active bound by its barrier (MTB1c at 64 partitions: spring2 at 0.004322
# against its bound 0.004328, 0.14% of the span short).
ON_BOUND_SHARE = 1e-2


# A schedule on a bound at more points than this is flagged in the verdict's reasons and the
# trajectory plot; one or two points (a take-off, a single spike) are a touch, not a limit.
FEW_POINTS = 2


def on_bound_points(sol) -> tuple[np.ndarray, np.ndarray]:
    """(at_lower, at_upper), each (points, nu) bool: where each control lies within
    ON_BOUND_SHARE of its span of its lower / upper bound (the upper one the resolution bound
    where that is lower; an infinite bound is never met)."""
    p = sol.problem
    upper = np.asarray(resolved_ctrl_upper(p, sol.options.partitions), float)
    lower = np.asarray(p.ctrl_lower, float)
    u = np.asarray(sol.trajectory.ctrl, float)
    spread = np.maximum(np.ptp(u, axis=0), 1.0) if u.size else np.ones(len(lower))
    span = np.where(np.isfinite(upper - lower), upper - lower, spread)
    tol = ON_BOUND_SHARE * span
    with np.errstate(invalid="ignore"):  # inf - inf where a bound is infinite: never met
        at_lo = np.isfinite(lower) & (u <= lower + tol)
        at_hi = np.isfinite(upper) & (u >= upper - tol)
    return at_lo, at_hi


def controls_on_bounds(sol) -> dict[str, dict]:
    """Per actuator whose schedule touches a bound: the share and the count of points at the
    lower and at the upper bound, the bounds' values, whether the upper bound is the resolution
    bound (which the mesh step sets) or the problem's own, and whether the control is a spring's
    stiffness (whose lower bound 0 is a spring switched off, no limit). Actuators never on a
    bound are left out."""
    p = sol.problem
    upper = resolved_ctrl_upper(p, sol.options.partitions)
    lower = np.asarray(p.ctrl_lower, float)
    u = np.asarray(sol.trajectory.ctrl, float)
    spring = np.asarray(p.model.stiffness_per_ctrl) > 0
    at_lo, at_hi = on_bound_points(sol)
    out = {}
    for j, name in enumerate(p.model.actuator_names):
        lo, hi = lower[j], float(upper[j])
        n_lo, n_hi = int(at_lo[:, j].sum()), int(at_hi[:, j].sum())
        if n_lo or n_hi:
            out[name] = {
                "lower_share": n_lo / len(u),
                "upper_share": n_hi / len(u),
                "lower_points": n_lo,
                "upper_points": n_hi,
                "points": len(u),
                "lower": float(lo),
                "upper": hi if np.isfinite(hi) else None,
                "upper_is_resolution": bool(hi < float(p.ctrl_upper[j])),
                "spring": bool(spring[j]),
            }
    return out


def describe_bounds(on: dict[str, dict], min_points: int = 1) -> list[str]:
    """One line per actuator on a bound at min_points points or more: 'spring2 on its
    resolution bound 0.0173 at 8% of the points (12 of 145)'. A spring's lower bound 0 (the
    spring switched off) is no news and is left out."""
    lines = []
    for name, d in on.items():
        n_hi = d["upper_points"]
        if n_hi >= min_points and n_hi > 0 and d["upper"] is not None:
            kind = "resolution bound" if d["upper_is_resolution"] else "upper bound"
            lines.append(
                f"{name} on its {kind} {d['upper']:.4g} at {_share(n_hi, d)}"
                + (
                    " (a stiffer spring needs a smaller [resolution] step)"
                    if d["upper_is_resolution"]
                    else ""
                )
            )
        n_lo = d["lower_points"]
        if not d["spring"] and n_lo >= min_points and n_lo > 0:
            lines.append(f"{name} on its lower bound {d['lower']:.4g} at {_share(n_lo, d)}")
    return lines


def _share(points: int, d: dict) -> str:
    return f"{100 * points / d['points']:.2g}% of the points ({points} of {d['points']})"
