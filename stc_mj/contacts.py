"""Contact facts of a compiled model: the geom pairs MuJoCo could put in contact, whether the
model switches contacts off, and its floating base's vertical coordinate."""

from __future__ import annotations

import mujoco
import numpy as np


def contacts_disabled(m: mujoco.MjModel) -> bool:
    """The model's options switch MuJoCo's contacts off (the contact or the constraint flag)."""
    off = int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    return bool(m.opt.disableflags & off)


def vertical_base_dof(m: mujoco.MjModel) -> tuple[int, int]:
    """(qpos address, dof address) of the floating base's vertical coordinate: a free joint's
    z, or a slide joint along +z whose body hangs from the world."""
    for j in range(m.njnt):
        if m.body_parentid[m.jnt_bodyid[j]] != 0:
            continue
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            return int(m.jnt_qposadr[j]) + 2, int(m.jnt_dofadr[j]) + 2
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE and np.allclose(
            m.jnt_axis[j], (0.0, 0.0, 1.0)
        ):
            return int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j])
    raise ValueError("the model has no floating base with a vertical coordinate (free or z slide)")


def contact_pairs(m: mujoco.MjModel) -> list[tuple[str, str]]:
    """Geom pairs that MuJoCo could put in contact in the model as written (both geoms not on
    the same body, compatible contype/conaffinity, not parent and child) and explicit <pair>s;
    empty when the model disables contacts itself.

    The explicit pairs come first, then (g1, g2) with g1 < g2 in ascending order. Every test
    depends on a geom only through its weld body, contype and conaffinity, so geoms are grouped
    by those three and the groups compared (NumPy, blocks of rows): time grows with the number
    of groups squared plus the pairs found, not with the geoms squared.
    """
    if contacts_disabled(m):
        return []
    geom = mujoco.mjtObj.mjOBJ_GEOM
    names = [mujoco.mj_id2name(m, geom, g) or f"geom{g}" for g in range(m.ngeom)]
    pairs = [(names[m.pair_geom1[i]], names[m.pair_geom2[i]]) for i in range(m.npair)]
    if m.ngeom < 2:
        return pairs
    weld = np.asarray(m.body_weldid, np.int64)
    keys, group = np.unique(
        np.stack(
            [
                weld[m.geom_bodyid],
                m.geom_contype.astype(np.int64),
                m.geom_conaffinity.astype(np.int64),
            ],
            axis=1,
        ),
        axis=0,
        return_inverse=True,
    )
    group = group.ravel()
    k_root, k_type, k_aff = keys[:, 0], keys[:, 1], keys[:, 2]
    k_parent = weld[np.asarray(m.body_parentid, np.int64)[k_root]]  # weld body of the parent
    filter_parent = not m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_FILTERPARENT)
    first, second = [], []
    rows = max(1, 4_000_000 // len(keys))  # rows of the group-pair table at a time
    for lo in range(0, len(keys), rows):
        a = np.arange(lo, min(lo + rows, len(keys)))[:, None]
        b = np.arange(len(keys))[None, :]
        ok = (a < b) & (k_root[a] != k_root[b])
        ok &= ((k_type[a] & k_aff[b]) | (k_type[b] & k_aff[a])) != 0
        if filter_parent:
            related = (k_parent[a] == k_root[b]) | (k_parent[b] == k_root[a])
            ok &= ~(related & (k_root[a] != 0) & (k_root[b] != 0))
        i, j = np.nonzero(ok)
        first.append(i + lo)
        second.append(j)
    gi, gj = np.concatenate(first), np.concatenate(second)
    # Every geom of group gi with every geom of group gj (members listed by sorting on group).
    members = np.argsort(group, kind="stable")
    count = np.bincount(group, minlength=len(keys))
    start = np.cumsum(count) - count
    n = count[gi] * count[gj]
    e = np.repeat(np.arange(gi.size), n)  # the group pair of each geom pair
    local = np.arange(e.size) - np.repeat(np.cumsum(n) - n, n)
    x = members[start[gi[e]] + local // count[gj[e]]]
    y = members[start[gj[e]] + local % count[gj[e]]]
    g1, g2 = np.minimum(x, y), np.maximum(x, y)
    order = np.lexsort((g2, g1))
    pairs.extend(
        (names[p], names[q]) for p, q in zip(g1[order].tolist(), g2[order].tolist(), strict=True)
    )
    return pairs
