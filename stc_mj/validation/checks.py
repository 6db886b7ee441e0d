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
