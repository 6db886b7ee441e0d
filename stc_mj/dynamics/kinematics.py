"""Forward kinematics and actuator models of any hinge/slide MuJoCo model, in CasADi symbols.

Written from the model's tree (body offsets and orientations, joint axes and anchors, qpos0), so
that objectives and path constraints have exact derivatives; MuJoCo itself supplies the dynamics
(`residual.py`). World frame, metres; q in MuJoCo's qpos units (radians for hinges, metres for
slides). Tested against MuJoCo's own site_xpos, xipos and actuator_force.

The actuator model covers joint transmissions whose force is
    force = (g0 + g1 * length + g2 * velocity) * ctrl + b0 + b1 * length + b2 * velocity,
length = gear * (qpos - 0) and velocity = gear * qvel: MuJoCo's motor, position and velocity
servos and `general` actuators with fixed or affine gain and bias (the lamp's springs among them).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import mujoco
import numpy as np

from .planar import Actuator, joint_actuator, planar_chain

HINGE, SLIDE = int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)


def check_joints(m: mujoco.MjModel) -> None:
    """Refuse models whose joints are not all hinges and slides (one qpos per dof)."""
    for j in range(m.njnt):
        kind = int(m.jnt_type[j])
        if kind not in (HINGE, SLIDE):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"#{j}"
            what = mujoco.mjtJoint(kind).name.removeprefix("mjJNT_").lower()
            raise ValueError(
                f"joint '{name}' is a {what} joint; only hinge and slide joints are supported "
                "(replace a free joint by three slides and three hinges, or a planar base by "
                "two slides and a hinge)"
            )


def _rotation(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    """Rotation matrix about the unit axis by angle (right-handed), Rodrigues' formula."""
    k = ca.DM([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return ca.DM.eye(3) + ca.sin(angle) * k + (1 - ca.cos(angle)) * (k @ k)


def _quat_matrix(quat: np.ndarray) -> np.ndarray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray(quat, float))
    return out.reshape(3, 3)


def body_frames(m: mujoco.MjModel, q: ca.SX) -> tuple[list, list]:
    """World position (3,) and rotation (3, 3) of every body's frame (body 0 is the world)."""
    pos: list = [ca.DM.zeros(3)]
    rot: list = [ca.DM.eye(3)]
    for b in range(1, m.nbody):
        parent = int(m.body_parentid[b])
        p = pos[parent] + rot[parent] @ ca.DM(m.body_pos[b])
        r = rot[parent] @ ca.DM(_quat_matrix(m.body_quat[b]))
        for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
            adr = int(m.jnt_qposadr[j])
            x = q[adr] - m.qpos0[adr]
            axis = np.asarray(m.jnt_axis[j], float)
            if int(m.jnt_type[j]) == HINGE:
                anchor = ca.DM(m.jnt_pos[j])
                turn = _rotation(axis, x)
                p = p + r @ (anchor - turn @ anchor)  # rotate about the joint's anchor
                r = r @ turn
            else:
                p = p + r @ ca.DM(axis) * x
        pos.append(p)
        rot.append(r)
    return pos, rot


@dataclass(frozen=True, eq=False)
class Kinematics:
    """CasADi functions of one point in time; q, v: (nq,), ctrl: (nu,)."""

    site_positions: ca.Function  # q -> (3, nsite) world positions, m
    body_positions: ca.Function  # q -> (3, nbody) centres of mass of every body (world first), m
    centre_of_mass: ca.Function  # q -> (3,) of all moving bodies, m
    actuator_force: ca.Function | None  # (q, v, ctrl) -> (nu,) N or N.m; None if not modelled
    power: ca.Function | None  # (q, v, ctrl) -> sum of force * actuator velocity, W
    actuators: tuple[Actuator, ...]
    unmodelled_actuators: str  # why actuator_force is None, "" otherwise
    site_names: tuple[str, ...]
    body_names: tuple[str, ...]
    moving_sites: tuple[int, ...]  # sites on bodies that a joint moves
    nq: int
    nu: int
    gravity: np.ndarray  # (3,) m/s^2
    planar: bool  # a planar chain (base slides x, z and hinges about -y): thesis coordinates

    def point(self, name: str) -> tuple[ca.Function, str]:
        """q -> (3,) position of the site, or else the body's centre of mass, called name."""
        if name in self.site_names:
            i = self.site_names.index(name)
            q = ca.SX.sym("q", self.nq)
            return ca.Function(f"site_{name}", [q], [self.site_positions(q)[:, i]]), "site"
        if name in self.body_names:
            i = self.body_names.index(name)
            q = ca.SX.sym("q", self.nq)
            return ca.Function(f"body_{name}", [q], [self.body_positions(q)[:, i]]), "body"
        raise ValueError(
            f"no site or body named '{name}'; sites: {', '.join(self.site_names) or 'none'}; "
            f"bodies: {', '.join(self.body_names[1:]) or 'none'}"
        )


def moving_bodies(m: mujoco.MjModel) -> list[int]:
    """Bodies that some joint moves (their own or an ancestor's), in tree order."""
    moving: list[int] = []
    for b in range(1, m.nbody):
        if m.body_jntnum[b] > 0 or int(m.body_parentid[b]) in moving:
            moving.append(b)
    return moving


def kinematics(m: mujoco.MjModel) -> Kinematics:
    """Build the functions for the model (hinge and slide joints only)."""
    check_joints(m)
    nq, nu = m.nq, m.nu
    q, v, ctrl = ca.SX.sym("q", nq), ca.SX.sym("v", nq), ca.SX.sym("ctrl", nu)
    pos, rot = body_frames(m, q)
    sites = [
        pos[int(m.site_bodyid[s])] + rot[int(m.site_bodyid[s])] @ ca.DM(m.site_pos[s])
        for s in range(m.nsite)
    ]
    coms = [pos[b] + rot[b] @ ca.DM(m.body_ipos[b]) for b in range(m.nbody)]
    mass = np.asarray(m.body_mass, float)
    total = float(mass[1:].sum())
    com = sum(mass[b] * coms[b] for b in range(1, m.nbody)) / total if total > 0 else coms[0]

    actuators, why = [], ""
    try:
        actuators = [joint_actuator(m, a) for a in range(nu)]
    except ValueError as exc:
        why = str(exc)
    force_fn = power_fn = None
    if not why:
        force, velocity = [], []
        for i, act in enumerate(actuators):
            f, vel = act.force(q, v, ctrl[i])
            force.append(f)
            velocity.append(vel)
        f = ca.vertcat(*force) if force else ca.SX.zeros(0)
        w = ca.vertcat(*velocity) if velocity else ca.SX.zeros(0)
        force_fn = ca.Function("actuator_force", [q, v, ctrl], [f])
        power_fn = ca.Function("power", [q, v, ctrl], [ca.dot(f, w) if force else ca.SX(0)])

    moving = moving_bodies(m)
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, s) or f"#{s}" for s in range(m.nsite)]
    bodies = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or f"#{b}" for b in range(m.nbody)]
    return Kinematics(
        site_positions=ca.Function(
            "site_positions", [q], [ca.horzcat(*sites) if sites else ca.SX.zeros(3, 0)]
        ),
        body_positions=ca.Function("body_positions", [q], [ca.horzcat(*coms)]),
        centre_of_mass=ca.Function("centre_of_mass", [q], [com]),
        actuator_force=force_fn,
        power=power_fn,
        actuators=tuple(actuators),
        unmodelled_actuators=why,
        site_names=tuple(names),
        body_names=tuple(bodies),
        moving_sites=tuple(s for s in range(m.nsite) if int(m.site_bodyid[s]) in moving),
        nq=nq,
        nu=nu,
        gravity=np.array(m.opt.gravity, float),
        planar=is_planar_chain(m),
    )


def is_planar_chain(m: mujoco.MjModel) -> bool:
    """planar.planar_chain accepts the model (passive elements allowed): thesis coordinates."""
    try:
        planar_chain(m, passive_ok=True)
    except ValueError:
        return False
    return True
