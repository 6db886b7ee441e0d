"""The structure of a planar chain read from a MuJoCo model, resolved once by name.

A planar chain moves in the world x-z plane. Its root body carries a slide along x, a slide along z
and a hinge about -y (the absolute angle of the first link); every further body carries one hinge
about -y. Bodies are not rotated in their parent (identity quaternion) and lie in the plane y = 0.
All lengths in metres, masses in kg, inertias in kg.m^2 about the body's centre of mass and the
y axis, angles in radians.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass(frozen=True, eq=False)
class Actuator:
    """A MuJoCo actuator on one joint whose force is affine in ctrl, length and velocity.

    force = (gain[0] + gain[1] * length + gain[2] * velocity) * ctrl
            + bias[0] + bias[1] * length + bias[2] * velocity,
    with length = gear * qpos[dof] and velocity = gear * qvel[dof]; the generalised force on the
    dof is gear * force. For the lamp's springs gain = (rest, -1, 0): force = ctrl * (rest - angle).
    """

    name: str
    dof: int
    gear: float
    gain: tuple[float, float, float]
    bias: tuple[float, float, float]

    def force(self, q, v, ctrl):
        """(force, velocity) of the actuator at q, v (nq,) for its control ctrl (a scalar);
        works on numbers and CasADi symbols alike."""
        length, vel = self.gear * q[self.dof], self.gear * v[self.dof]
        gain = self.gain[0] + self.gain[1] * length + self.gain[2] * vel
        return gain * ctrl + self.bias[0] + self.bias[1] * length + self.bias[2] * vel, vel


@dataclass(frozen=True, eq=False)
class PlanarChain:
    """Geometry and mass of a planar chain (links in chain order, link 0 is the root)."""

    link_names: tuple[str, ...]
    parent: tuple[int, ...]  # parent link index, -1 for the root
    offset: np.ndarray  # (n, 2): body origin (x, z) in the parent link's frame (world for root)
    com: np.ndarray  # (n, 2): centre of mass (x, z) in the link's frame
    mass: np.ndarray  # (n,)
    inertia_y: np.ndarray  # (n,) about the centre of mass, y axis
    gravity: float  # m/s^2, positive downwards (-gravity along z)
    site_names: tuple[str, ...]
    site_link: tuple[int, ...]
    site_pos: np.ndarray  # (nsite, 2): (x, z) in the link's frame
    actuators: tuple[Actuator, ...]
    nq: int

    @property
    def nlinks(self) -> int:
        """Number of links n."""
        return len(self.link_names)


def _name(m: mujoco.MjModel, obj: mujoco.mjtObj, i: int) -> str:
    return mujoco.mj_id2name(m, obj, i) or f"#{i}"


def _refuse(msg: str) -> None:
    raise ValueError(f"not a planar chain: {msg}")


def _inertia_about_y(m: mujoco.MjModel, b: int) -> float:
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, m.body_iquat[b])
    rot = rot.reshape(3, 3)
    full = rot @ np.diag(m.body_inertia[b]) @ rot.T
    if abs(full[0, 1]) > 1e-12 * full[1, 1] or abs(full[1, 2]) > 1e-12 * full[1, 1]:
        _refuse(f"body '{_name(m, mujoco.mjtObj.mjOBJ_BODY, b)}' has inertia products with y")
    return float(full[1, 1])


def planar_chain(m: mujoco.MjModel, *, passive_ok: bool = False) -> PlanarChain:
    """Read the chain from the model; raise ValueError naming what does not fit.

    passive_ok: accept joint damping, stiffness and armature (which PlanarChain does not
    carry, so the symbolic backend refuses them; geometry and names are still right)."""
    if m.nq != m.nv:
        _refuse(f"nq = {m.nq} differs from nv = {m.nv} (ball or free joints are not planar)")
    bodies = list(range(1, m.nbody))
    if not bodies:
        _refuse("the model has no bodies")
    link_of_body = {b: i for i, b in enumerate(bodies)}
    parent, offset, com, mass, inertia = [], [], [], [], []
    qadr_expected = 0
    for i, b in enumerate(bodies):
        name = _name(m, mujoco.mjtObj.mjOBJ_BODY, b)
        pb = int(m.body_parentid[b])
        parent.append(-1 if pb == 0 else link_of_body[pb])
        if (i == 0) != (pb == 0):
            _refuse(f"body '{name}': exactly one body may hang from the world")
        if not np.allclose(m.body_quat[b], [1, 0, 0, 0]) or abs(m.body_pos[b][1]) > 0:
            _refuse(f"body '{name}' is rotated or lies off the plane y = 0")
        joints = range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b])
        slide, hinge = int(mujoco.mjtJoint.mjJNT_SLIDE), int(mujoco.mjtJoint.mjJNT_HINGE)
        want = [(slide, (1, 0, 0)), (slide, (0, 0, 1))] if i == 0 else []
        want.append((hinge, (0, -1, 0)))
        have = [(int(m.jnt_type[j]), m.jnt_axis[j]) for j in joints]
        if len(have) != len(want) or any(
            k != wk or not np.allclose(a, wa) for (k, a), (wk, wa) in zip(have, want, strict=False)
        ):
            _refuse(
                f"body '{name}' must have joints "
                + ("slide x, slide z, hinge -y" if i == 0 else "one hinge about -y")
            )
        for j in joints:
            if m.jnt_qposadr[j] != qadr_expected:
                _refuse("joints are not in chain order in qpos")
            if np.any(m.jnt_pos[j] != 0):
                _refuse(f"joint '{_name(m, mujoco.mjtObj.mjOBJ_JOINT, j)}' is off the body origin")
            qadr_expected += 1
        offset.append(m.body_pos[b][[0, 2]])
        com.append(m.body_ipos[b][[0, 2]])
        if abs(m.body_ipos[b][1]) > 0:
            _refuse(f"body '{name}' has its centre of mass off the plane")
        mass.append(m.body_mass[b])
        inertia.append(_inertia_about_y(m, b))
    passive = np.any(m.dof_damping) or np.any(m.jnt_stiffness) or np.any(m.dof_armature)
    if passive and not passive_ok:
        _refuse("joint damping, stiffness and armature are not modelled by the symbolic backend")
    g = m.opt.gravity
    if g[0] != 0 or g[1] != 0:
        _refuse("gravity must point along -z")
    site_names, site_link, site_pos = [], [], []
    for s in range(m.nsite):
        site_names.append(_name(m, mujoco.mjtObj.mjOBJ_SITE, s))
        site_link.append(link_of_body[int(m.site_bodyid[s])])
        site_pos.append(m.site_pos[s][[0, 2]])
    return PlanarChain(
        link_names=tuple(_name(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in bodies),
        parent=tuple(parent),
        offset=np.array(offset),
        com=np.array(com),
        mass=np.array(mass),
        inertia_y=np.array(inertia),
        gravity=float(-g[2]),
        site_names=tuple(site_names),
        site_link=tuple(site_link),
        site_pos=np.array(site_pos).reshape(-1, 2),
        actuators=tuple(joint_actuator(m, a) for a in range(m.nu)),
        nq=m.nq,
    )


def joint_actuator(m: mujoco.MjModel, a: int) -> Actuator:
    """Actuator a as an affine joint actuator; ValueError naming it if it is not one."""
    name = _name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a)
    gaintype, biastype = int(m.actuator_gaintype[a]), int(m.actuator_biastype[a])
    if int(m.actuator_trntype[a]) != int(mujoco.mjtTrn.mjTRN_JOINT) or m.actuator_dyntype[a] != 0:
        raise ValueError(f"actuator '{name}': only joint actuators without dynamics are supported")
    if gaintype not in (int(mujoco.mjtGain.mjGAIN_FIXED), int(mujoco.mjtGain.mjGAIN_AFFINE)):
        raise ValueError(f"actuator '{name}': gain must be fixed or affine")
    if biastype not in (int(mujoco.mjtBias.mjBIAS_NONE), int(mujoco.mjtBias.mjBIAS_AFFINE)):
        raise ValueError(f"actuator '{name}': bias must be none or affine")
    if m.actuator_forcelimited[a]:
        raise ValueError(
            f"actuator '{name}': forcelimited makes the force non-smooth in ctrl; "
            "bound the control with ctrlrange instead"
        )
    g, b = m.actuator_gainprm[a], m.actuator_biasprm[a]
    gain = (float(g[0]), float(g[1]), float(g[2]))
    if gaintype == int(mujoco.mjtGain.mjGAIN_FIXED):
        gain = (gain[0], 0.0, 0.0)
    bias = (float(b[0]), float(b[1]), float(b[2]))
    if biastype == int(mujoco.mjtBias.mjBIAS_NONE):
        bias = (0.0, 0.0, 0.0)
    return Actuator(
        name=name,
        dof=int(m.jnt_dofadr[m.actuator_trnid[a][0]]),
        gear=float(m.actuator_gear[a][0]),
        gain=gain,
        bias=bias,
    )
