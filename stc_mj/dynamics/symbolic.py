"""An independent derivation of a planar chain's equations of motion, in CasADi symbols.

Lagrangian mechanics from the chain's geometry and masses (see `planar.py`), nothing from MuJoCo's
dynamics: L(q, v) = T - V with T = sum_i (m_i |c_i'|^2 + I_i theta_i'^2) / 2 and
V = sum_i m_i g z_i, so the generalised force needed for an acceleration a is

    qfrc(q, v, a) = d/dt dL/dv - dL/dq = (d^2L/dv dq) v + (d^2L/dv^2) a - dL/dq,

in MuJoCo's qpos coordinates (base x, z in metres; hinge angles in radians; forces in N and N.m).
The actuator model is MuJoCo's affine one written out (see `planar.Actuator`). Used by the tests
as a witness for MuJoCo's inverse dynamics and as the `symbolic` backend with exact derivatives.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .planar import PlanarChain


@dataclass(frozen=True, eq=False)
class SymbolicModel:
    """CasADi functions of one point in time. q, v, a: (nq,); ctrl: (nu,); z = [q; v; a; ctrl]."""

    inverse_dynamics: ca.Function  # (q, v, a) -> qfrc (nv,)
    actuator_force: ca.Function  # (q, v, ctrl) -> actuator force (nu,), N or N.m
    actuator_velocity: ca.Function  # (v) -> actuator velocity (nu,), m/s or rad/s
    actuator_qfrc: ca.Function  # (q, v, ctrl) -> generalised actuator force (nv,)
    residual: ca.Function  # (z) -> qfrc_inverse - qfrc_actuator (nv,)
    power: ca.Function  # (q, v, ctrl) -> total mechanical power of the actuators, W
    site_positions: ca.Function  # (q) -> (2, nsite): x, z of every site, metres
    centre_of_mass: ca.Function  # (q) -> (2,): x, z of the whole chain's centre of mass
    mass_matrix: ca.Function  # (q) -> (nv, nv)
    nq: int
    nu: int
    gravity: float  # m/s^2, downwards


def _rot(theta: ca.SX) -> ca.SX:
    c, s = ca.cos(theta), ca.sin(theta)
    return ca.vertcat(ca.horzcat(c, -s), ca.horzcat(s, c))


def _frames(chain: PlanarChain, q: ca.SX) -> tuple[list[ca.SX], list[ca.SX]]:
    """World origin (2,) and absolute angle of every link's frame."""
    origins: list[ca.SX] = []
    angles: list[ca.SX] = []
    for i, p in enumerate(chain.parent):
        if p < 0:
            origins.append(ca.DM(chain.offset[i]) + q[0:2])
            angles.append(q[2])
        else:
            origins.append(origins[p] + _rot(angles[p]) @ ca.DM(chain.offset[i]))
            angles.append(angles[p] + q[2 + i])
    return origins, angles


def symbolic_model(chain: PlanarChain) -> SymbolicModel:
    """Build the CasADi functions for the chain."""
    nq, nu = chain.nq, len(chain.actuators)
    q, v, a = ca.SX.sym("q", nq), ca.SX.sym("v", nq), ca.SX.sym("a", nq)
    ctrl = ca.SX.sym("ctrl", nu)
    origins, angles = _frames(chain, q)
    coms = [o + _rot(th) @ ca.DM(c) for o, th, c in zip(origins, angles, chain.com, strict=True)]

    kinetic, potential = 0, 0
    for c, th, m, inertia in zip(coms, angles, chain.mass, chain.inertia_y, strict=True):
        c_dot = ca.jtimes(c, q, v)
        th_dot = ca.jtimes(th, q, v)
        kinetic += 0.5 * m * ca.dot(c_dot, c_dot) + 0.5 * inertia * th_dot**2
        potential += m * chain.gravity * c[1]
    lagrangian = kinetic - potential
    momentum = ca.gradient(lagrangian, v)
    qfrc_inverse = (
        ca.jacobian(momentum, q) @ v + ca.jacobian(momentum, v) @ a - ca.gradient(lagrangian, q)
    )

    force, velocity = [], []
    qfrc_act = ca.SX.zeros(nq)
    for i, act in enumerate(chain.actuators):
        f, vel = act.force(q, v, ctrl[i])
        force.append(f)
        velocity.append(vel)
        qfrc_act[act.dof] += act.gear * f
    force_v = ca.vertcat(*force) if force else ca.SX.zeros(0)
    velocity_v = ca.vertcat(*velocity) if velocity else ca.SX.zeros(0)

    sites = [
        origins[link] + _rot(angles[link]) @ ca.DM(pos)
        for link, pos in zip(chain.site_link, chain.site_pos, strict=True)
    ]
    total_mass = float(np.sum(chain.mass))
    com = sum(m * c for m, c in zip(chain.mass, coms, strict=True)) / total_mass
    z = ca.vertcat(q, v, a, ctrl)
    residual = ca.Function("residual", [z], [qfrc_inverse - qfrc_act])
    return SymbolicModel(
        inverse_dynamics=ca.Function("inverse_dynamics", [q, v, a], [qfrc_inverse]),
        actuator_force=ca.Function("actuator_force", [q, v, ctrl], [force_v]),
        actuator_velocity=ca.Function("actuator_velocity", [v], [velocity_v]),
        actuator_qfrc=ca.Function("actuator_qfrc", [q, v, ctrl], [qfrc_act]),
        residual=residual,
        power=ca.Function("power", [q, v, ctrl], [ca.dot(force_v, velocity_v)]),
        site_positions=ca.Function(
            "site_positions", [q], [ca.horzcat(*sites) if sites else ca.SX.zeros(2, 0)]
        ),
        centre_of_mass=ca.Function("centre_of_mass", [q], [com]),
        mass_matrix=ca.Function("mass_matrix", [q], [ca.jacobian(momentum, v)]),
        nq=nq,
        nu=nu,
        gravity=chain.gravity,
    )
