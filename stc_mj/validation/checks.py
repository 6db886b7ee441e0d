"""Physical checks along a trajectory, computed with MuJoCo: free-flight invariants, resolution.

In free flight with internal springs only, the horizontal linear momentum is constant, the
vertical one changes at -M g, and the angular momentum about the centre of mass is constant.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

WORLD = 0  # MuJoCo's world body: subtree_com/linvel/angmom of body 0 are the whole model's


@dataclass(frozen=True, eq=False)
class Invariants:
    """Momenta at every point and their drifts (max - min over the motion)."""

    t: np.ndarray  # (n,) s
    momentum_x: np.ndarray  # (n,) N.s
    momentum_z_plus_mgt: np.ndarray  # (n,) N.s: P_z + M g t, constant in free flight
    angular_momentum: np.ndarray  # (n,) kg.m^2/s about the centre of mass, around -y

    @staticmethod
    def _drift(x: np.ndarray) -> float:
        return float(np.nanmax(x) - np.nanmin(x)) if x.size else 0.0

    @property
    def drift(self) -> dict[str, float]:
        """Max - min of each invariant over the motion (N.s, N.s, kg.m^2/s); NaNs ignored."""
        return {
            "momentum_x_Ns": self._drift(self.momentum_x),
            "momentum_z_plus_Mgt_Ns": self._drift(self.momentum_z_plus_mgt),
            "angular_momentum_kgm2_s": self._drift(self.angular_momentum),
        }


_AXIS_TOL = 1e-9  # a joint axis counts as x, z or y when within this of it


def _axis_is(axis: np.ndarray, e: tuple[float, float, float]) -> bool:
    a = np.asarray(axis, float)
    n = float(np.linalg.norm(a))
    return n > 0 and bool(np.allclose(np.abs(a / n), e, atol=_AXIS_TOL))


def invariants_apply(m: mujoco.MjModel) -> str:
    """'' when the free-flight invariants hold for m's motions, else why not: they need every
    body to hang from one planar floating base (slides along x and z and a hinge about y on the
    body attached to the world), motion in the x-z plane, no forces from outside (fluid,
    equality constraints) and contacts off."""
    roots = sorted({int(m.body_rootid[b]) for b in range(1, m.nbody) if m.body_dofnum[b] > 0})
    if len(roots) != 1:
        return f"the model has {len(roots)} moving trees, not one floating base"
    root = roots[0]
    joints = [j for j in range(m.njnt) if int(m.jnt_bodyid[j]) == root]
    kinds = sorted(
        (
            "slide_x"
            if _axis_is(m.jnt_axis[j], (1, 0, 0))
            else "slide_z"
            if _axis_is(m.jnt_axis[j], (0, 0, 1))
            else "slide"
        )
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE
        else ("hinge_y" if _axis_is(m.jnt_axis[j], (0, 1, 0)) else "hinge")
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
        else "ball or free"
        for j in joints
    )
    name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, root) or f"body {root}"
    if kinds != ["hinge_y", "slide_x", "slide_z"]:
        return (
            f"body '{name}' is not a planar floating base (its joints: {', '.join(kinds) or 'none'}"
            "; the world pushes on it)"
        )
    moving = [j for j in range(m.njnt) if m.jnt_bodyid[j] != root]
    if any(
        m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE or not _axis_is(m.jnt_axis[j], (0, 1, 0))
        for j in moving
    ):
        return "some joint moves the model out of the x-z plane"
    if m.opt.density > 0 or m.opt.viscosity > 0:
        return "the medium's fluid forces (density, viscosity) act from outside"
    if m.neq > 0:
        return "equality constraints can push from outside"
    return ""


def invariants(m: mujoco.MjModel, t: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> Invariants:
    """Linear momentum and angular momentum about the centre of mass of the whole model."""
    d = mujoco.MjData(m)
    root = WORLD  # the world's subtree is the whole model, however many bodies hang from it
    mass = float(m.body_subtreemass[root])
    g = -float(m.opt.gravity[2])
    px, pz, lam = (np.empty(len(t)) for _ in range(3))
    for i, (q, v) in enumerate(zip(qpos, qvel, strict=True)):
        d.qpos[:], d.qvel[:] = q, v
        mujoco.mj_forward(m, d)
        mujoco.mj_subtreeVel(m, d)
        px[i] = mass * d.subtree_linvel[root, 0]
        pz[i] = mass * d.subtree_linvel[root, 2] + mass * g * t[i]
        lam[i] = -d.subtree_angmom[root, 1]  # around -y: positive counter-clockwise in the plane
    return Invariants(np.asarray(t, float), px, pz, lam)


@dataclass(frozen=True, eq=False)
class Resolution:
    """Spring natural frequency times mesh step, per interval and actuator (max over its points)."""

    omega_h: np.ndarray  # (partitions, nu)
    threshold: float
    actuator_names: tuple[str, ...]

    def unresolved(self) -> list[str]:
        """One phrase per actuator with intervals over the threshold."""
        out = []
        for j, name in enumerate(self.actuator_names):
            bad = np.flatnonzero(self.omega_h[:, j] > self.threshold)
            if bad.size:
                out.append(
                    f"{name} unresolved on intervals {_ranges(bad)}: omega*h up to "
                    f"{self.omega_h[bad, j].max():.3g}"
                )
        return out


def resolution(
    omega: np.ndarray,
    t: np.ndarray,
    partitions: int,
    h: float,
    threshold: float,
    names: tuple[str, ...],
) -> Resolution:
    """omega (n, nu) in rad/s at the points t (n,): each interval takes the largest value over
    the points on it, nodes counting for both neighbouring intervals."""
    out = np.zeros((partitions, omega.shape[1]))
    for w, ti in zip(omega, t, strict=True):
        s = ti / h
        k = round(s)
        touching = (k - 1, k) if abs(s - k) < 1e-9 else (int(np.floor(s)),)
        for i in touching:
            if 0 <= i < partitions:
                out[i] = np.maximum(out[i], w * h)
    return Resolution(out, threshold, names)


def _ranges(idx: np.ndarray) -> str:
    """[1, 2, 3, 7] -> '1-3, 7'."""
    parts, start = [], idx[0]
    for a, b in zip(idx, list(idx[1:]) + [None], strict=True):
        if b is None or b != a + 1:
            parts.append(f"{start}" if start == a else f"{start}-{a}")
            start = b
    return ", ".join(parts)
