"""Conversion between the thesis's coordinates and MuJoCo's qpos for a planar chain.

Thesis coordinates (per point in time): base point (x0, y0) in metres, then the ABSOLUTE angle of
every link measured from the horizontal, in degrees. MuJoCo's qpos for the same chain: base x, base
z (metres), the root hinge (absolute angle of link 1, radians) and one RELATIVE hinge angle per
further link (radians). The thesis's y is MuJoCo's z.

For the lamp: thesis (x0, y0, q1, q2, q3) <-> qpos (base_x, base_z, q1, joint2, joint3) with
q2 = q1 + joint2 and q3 = q1 + joint2 + joint3.
"""

from __future__ import annotations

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
