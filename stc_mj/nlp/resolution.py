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
