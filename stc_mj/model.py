"""The packaged lamp model and name look-ups."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import mujoco
import numpy as np


def lamp_model_path() -> Path:
    """Path of the packaged thesis lamp MJCF (identical to models/luxo.xml in the repository)."""
    return Path(str(resources.files("stc_mj") / "data" / "luxo.xml"))


def compile_model(path: str | Path | None = None) -> mujoco.MjModel:
    """Compile an MJCF file as written (the packaged lamp when path is None)."""
    path = Path(path) if path is not None else lamp_model_path()
    if not path.is_file():
        raise FileNotFoundError(f"model file not found: {path}")
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        text = " ".join(line.strip() for line in str(exc).splitlines() if line.strip())
        raise ValueError(f"model {path} does not compile: {text or 'unknown error'}") from None


def load_model(path: str | Path | None = None) -> mujoco.MjModel:
    """The model as stc_mj optimises and replays it: compiled, with contacts disabled.

    Trajectories are contact-free: the floor of the lamp's problems is a constraint on the
    sites' heights, not a contact. See `contact_pairs` for what a model loses by this.
    """
    m = compile_model(path)
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    return m


def model_notes(path: str | Path | None = None) -> list[str]:
    """What stc_mj does to the model as written, in words (empty for the lamp)."""
    m = compile_model(path)
    notes = []
    pairs = contact_pairs(m)
    if pairs:
        shown = ", ".join(f"{a}/{b}" for a, b in pairs[:4]) + (" ..." if len(pairs) > 4 else "")
        notes.append(
            f"contacts are not modelled: {len(pairs)} geom pair(s) of the model could touch "
            f"({shown}); optimisation and replay are contact-free (contacts disabled)"
        )
    if path is None:
        return notes
    if m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
        notes.append(
            "the model integrates with RK4: derivatives use a copy with the Euler "
            "integrator (inverse dynamics do not depend on it); the replay uses RK4"
        )
    else:
        name = mujoco.mjtIntegrator(m.opt.integrator).name.removeprefix("mjINT_")
        notes.append(
            f"the model integrates with {name}; the replay uses RK4, a 4th-order judge of the "
            "same continuous dynamics (--replay-integrator model for the model's own)"
        )
    return notes


def contact_pairs(m: mujoco.MjModel) -> list[tuple[str, str]]:
    """Geom pairs that MuJoCo could put in contact in the model as written (both geoms not on
    the same body, compatible contype/conaffinity, not parent and child) and explicit <pair>s;
    empty when the model disables contacts itself."""
    off = int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    if m.opt.disableflags & off:
        return []
    name = lambda g: mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"  # noqa: E731
    root = lambda b: int(m.body_weldid[b])  # noqa: E731
    pairs = [(name(m.pair_geom1[i]), name(m.pair_geom2[i])) for i in range(m.npair)]
    filter_parent = not m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_FILTERPARENT)
    for g1 in range(m.ngeom):
        for g2 in range(g1 + 1, m.ngeom):
            b1, b2 = root(m.geom_bodyid[g1]), root(m.geom_bodyid[g2])
            if b1 == b2:
                continue
            if not (m.geom_contype[g1] & m.geom_conaffinity[g2]) and not (
                m.geom_contype[g2] & m.geom_conaffinity[g1]
            ):
                continue
            if filter_parent and b1 != 0 and b2 != 0:
                if root(m.body_parentid[b1]) == b2 or root(m.body_parentid[b2]) == b1:
                    continue
            pairs.append((name(g1), name(g2)))
    return pairs


def stiffness_per_ctrl(m: mujoco.MjModel) -> np.ndarray:
    """(nu,) joint stiffness per unit ctrl (N.m/rad or N/m): -gear^2 * gainprm[1] for a joint
    actuator with affine gain whose force falls with its length (the lamp's variable-stiffness
    springs, force = ctrl * (rest - angle)); 0 for every other actuator."""
    joint = m.actuator_trntype == int(mujoco.mjtTrn.mjTRN_JOINT)
    affine = m.actuator_gaintype == int(mujoco.mjtGain.mjGAIN_AFFINE)
    k = -(m.actuator_gear[:, 0] ** 2) * m.actuator_gainprm[:, 1]
    return np.where(joint & affine & (k > 0), k, 0.0)


def controls_are_stiffness(m: mujoco.MjModel) -> bool:
    """Every control is a spring's stiffness (the lamp, a [figure]): the modes' stiffness bounds
    and the N.m/rad labels apply."""
    return m.nu > 0 and bool(np.all(stiffness_per_ctrl(m) > 0))


def inverse_mass_diagonal(m: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """(M^-1)_jj from MuJoCo's inertia at every pose qpos (n, nq); (n, nv), 1/kg or 1/(kg.m^2)."""
    d = mujoco.MjData(m)
    out = np.empty((qpos.shape[0], m.nv))
    full = np.empty((m.nv, m.nv))
    for i, q in enumerate(qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_crb(m, d)
        mujoco.mj_fullM(m, d, full)
        out[i] = np.diag(np.linalg.inv(full))
    return out


def names(m: mujoco.MjModel, obj: mujoco.mjtObj, count: int) -> tuple[str, ...]:
    return tuple(mujoco.mj_id2name(m, obj, i) or f"#{i}" for i in range(count))


def joint_names(m: mujoco.MjModel) -> tuple[str, ...]:
    return names(m, mujoco.mjtObj.mjOBJ_JOINT, m.njnt)


def actuator_names(m: mujoco.MjModel) -> tuple[str, ...]:
    return names(m, mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu)
