"""Conversion between the thesis's coordinates and MuJoCo's qpos for a planar chain.

Thesis coordinates (per point in time): base point (x0, y0) in metres, then the ABSOLUTE angle of
every link measured from the horizontal, in degrees. MuJoCo's qpos for the same chain: base x, base
z (metres), the root hinge (absolute angle of link 1, radians) and one RELATIVE hinge angle per
further link (radians). The thesis's y is MuJoCo's z.

For the lamp: thesis (x0, y0, q1, q2, q3) <-> qpos (base_x, base_z, q1, joint2, joint3) with
q2 = q1 + joint2 and q3 = q1 + joint2 + joint3.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def thesis_coords(nq: int) -> tuple[str, ...]:
    """Names of the thesis coordinates for a chain with nq = 2 + number of links."""
    return ("x0", "y0") + tuple(f"q{i + 1}" for i in range(nq - 2))


def absolute_from_qpos_matrix(nq: int) -> np.ndarray:
    """Matrix A (nq, nq) with s_SI = A @ qpos: base unchanged, absolute angles in radians."""
    a = np.eye(nq)
    for i in range(2, nq):
        a[i, 2 : i + 1] = 1.0
    return a


def qpos_to_thesis(qpos: np.ndarray) -> np.ndarray:
    """qpos (..., nq) in MuJoCo units -> thesis coordinates (..., nq): metres and degrees."""
    qpos = np.asarray(qpos, dtype=float)
    s = qpos @ absolute_from_qpos_matrix(qpos.shape[-1]).T
    s[..., 2:] = np.degrees(s[..., 2:])
    return s


def thesis_to_qpos(s: np.ndarray) -> np.ndarray:
    """Thesis coordinates (..., nq) in metres and degrees -> qpos (..., nq) in MuJoCo units."""
    s = np.array(s, dtype=float)
    s[..., 2:] = np.radians(s[..., 2:])
    qpos = s.copy()
    qpos[..., 3:] = np.diff(s[..., 2:], axis=-1)
    return qpos


def thesis_rows(nq: int, coords: tuple[str, ...]) -> np.ndarray:
    """Rows of A (see absolute_from_qpos_matrix) selecting the named thesis coordinates."""
    names = thesis_coords(nq)
    unknown = [c for c in coords if c not in names]
    if unknown:
        raise ValueError(f"unknown pose coordinate(s) {unknown}; accepted: {list(names)}")
    a = absolute_from_qpos_matrix(nq)
    return a[[names.index(c) for c in coords]]


def thesis_values_si(coords: tuple[str, ...], values: tuple[float, ...]) -> np.ndarray:
    """Thesis values (metres, degrees) -> SI (metres, radians), matched by coordinate name."""
    return np.array(
        [v if c in ("x0", "y0") else np.radians(v) for c, v in zip(coords, values, strict=True)]
    )


@dataclass(frozen=True, eq=False)
class Coordinates:
    """The coordinates a person reads for a model: s = matrix @ qpos, then angles in degrees.

    For a planar chain (the lamp, a [figure]) these are the thesis coordinates (base point in
    metres, absolute link angles); for any other model the joints themselves, by name: hinges
    in degrees, slides in metres. `position` lists the coordinates whose Euclidean norm is the
    reported position deviation (the lamp's base point; a generic model's slides).
    """

    names: tuple[str, ...]
    matrix: np.ndarray  # (nq, nq), SI rows: metres and radians
    is_angle: np.ndarray  # (nq,) bool
    position: tuple[int, ...]
    kind: str  # "thesis" or "joints"

    def from_qpos(self, qpos: np.ndarray) -> np.ndarray:
        """qpos (..., nq) MuJoCo units -> coordinates (..., nq): metres and degrees."""
        s = np.asarray(qpos, dtype=float) @ self.matrix.T
        s[..., self.is_angle] = np.degrees(s[..., self.is_angle])
        return s

    def rows(self, names: tuple[str, ...]) -> np.ndarray:
        """Rows of matrix (SI) selecting the named coordinates."""
        unknown = [c for c in names if c not in self.names]
        if unknown:
            raise ValueError(
                f"unknown pose coordinate(s) {', '.join(unknown)}; accepted: "
                f"{', '.join(self.names)}"
            )
        return self.matrix[[self.names.index(c) for c in names]]

    def values_si(self, names: tuple[str, ...], values: tuple[float, ...]) -> np.ndarray:
        """Values as a person writes them (metres, degrees) -> metres and radians."""
        return np.array(
            [
                np.radians(v) if self.is_angle[self.names.index(c)] else float(v)
                for c, v in zip(names, values, strict=True)
            ]
        )

    def angle_rows(self) -> np.ndarray:
        """Rows of matrix for the angle coordinates (SI): the lamp's absolute angles."""
        return self.matrix[self.is_angle]


def coordinates(m) -> Coordinates:
    """Thesis coordinates for a planar chain, joint coordinates for any other model."""
    import mujoco

    from .dynamics.kinematics import check_joints, is_planar_chain

    if is_planar_chain(m):
        names = thesis_coords(m.nq)
        angle = np.array([i >= 2 for i in range(m.nq)])
        return Coordinates(names, absolute_from_qpos_matrix(m.nq), angle, (0, 1), "thesis")

    check_joints(m)
    names, angle = [], []
    for j in range(m.njnt):
        names.append(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}")
        angle.append(int(m.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_HINGE))
    if m.nq != m.njnt or m.nq != m.nv:
        raise ValueError("only hinge and slide joints are supported (one qpos per joint)")
    order = np.argsort([int(m.jnt_qposadr[j]) for j in range(m.njnt)])
    names = [names[j] for j in order]
    angle = np.array([angle[j] for j in order], bool)
    position = tuple(i for i in range(m.nq) if not angle[i])
    return Coordinates(tuple(names), np.eye(m.nq), angle, position, "joints")


def amount(value: float, unit: str) -> str:
    """'3.1e-04 rad (0.0178 deg)': a value in its unit ('' for none), an angle or angular
    rate also in degrees (the unit poses are given in)."""
    text = f"{value:.3g}" + (f" {unit}" if unit else "")
    if unit in ("rad", "rad/s"):
        text += f" ({math.degrees(value):.3g} {unit.replace('rad', 'deg')})"
    return text
