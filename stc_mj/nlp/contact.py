"""Contact forces as decision variables, and the constraint families of stance phases.

The forces f_c (world axes, N) at every point and contact site are scaled by the weight m g
(the NLP's variables are f_c / (m g), of order 1); bounds fix them to 0 where the site is not in
contact and keep f_z >= 0 where it is. Families (see phases.py for the schedule):

  friction cone   |f_x| <= mu f_z (and |f_y| for a spatial model): the exact cone in the plane,
                  its inscribed pyramid's outer square in space (a linear, always-smooth cone)
  stance pins     a site in stance stays at z = floor and does not slip: its position at every
                  point of the phase equals the phase's first point (x, y) and the floor (z)
  touchdown       where a stance begins after a flight the landing site's velocity is 0 (a
                  landing without an impulse)

Rigid bodies make some pins redundant (two sites on one foot: the toe's x follows from the
heel's x and both heights); redundant rows would break IPOPT's constraint qualification, so
each phase keeps a maximal independent set of rows, chosen by the rank of MuJoCo's site
Jacobians at a generic pose (z rows first, then x, then y).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import mujoco
import numpy as np

from ..model import Model
from ..phases import PointSchedule, point_schedule
from ..problem import Problem
from ..transcription import Layout

AXES = "xyz"
RANK_TOL = 1e-8  # relative singular value below which a pin row depends on the others


@dataclass(frozen=True, eq=False)
class ContactVariables:
    """The contact forces of one NLP: symbols, scale, bounds and the schedule on its points."""

    force: ca.MX  # (3 nsite, npts) forces / weight; rows (x, y, z) per site in contact.sites
    weight: float  # N: the model's total weight m |g| (the forces' unit)
    schedule: PointSchedule
    site_ids: tuple[int, ...]  # MuJoCo site index of every contact site
    free_axes: tuple[int, ...]  # world axes a force may have: (0, 2) for a model in the x-z plane
    lbx: np.ndarray  # bounds of vec(force), column-major like CasADi
    ubx: np.ndarray

    @property
    def newton(self) -> ca.MX:
        """(3 nsite, npts) the forces in N."""
        return self.weight * self.force


def planar_axes(model: Model, site_ids: tuple[int, ...]) -> tuple[int, ...]:
    """World axes along which the contact sites can move: (0, 2) when no site ever moves along
    y (the model lives in the x-z plane), else (0, 1, 2). Judged at two generic poses."""
    m = model.mj
    moves_y = max(
        float(np.abs(jac[1]).max(initial=0.0))
        for q in generic_poses(m, 2)
        for jac in site_jacobians(m, q, site_ids)
    )
    return (0, 2) if moves_y < 1e-12 else (0, 1, 2)


def site_jacobians(m: mujoco.MjModel, q: np.ndarray, site_ids) -> list[np.ndarray]:
    """MuJoCo's translational Jacobian (3, nv) of every site at the pose q, world axes."""
    d = mujoco.MjData(m)
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    out = []
    for s in site_ids:
        jac = np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jac, None, s)
        out.append(jac)
    return out


def generic_poses(m: mujoco.MjModel, n: int) -> list[np.ndarray]:
    """n reproducible pseudo-random poses inside the joint ranges (+-1 where unlimited)."""
    rng = np.random.default_rng(20040)
    lo = np.where(m.jnt_limited, m.jnt_range[:, 0], -1.0)
    hi = np.where(m.jnt_limited, m.jnt_range[:, 1], 1.0)
    out = []
    for _ in range(n):
        q = np.array(m.qpos0, float)
        q[m.jnt_qposadr] = rng.uniform(lo, hi)
        out.append(q)
    return out


def pin_rows(model: Model, site_ids: list[int], axes: tuple[int, ...]) -> list[tuple[int, int]]:
    """(index into site_ids, world axis) of a maximal independent set of position rows, z of
    every site first, then the horizontal axes."""
    m = model.mj
    jacs = site_jacobians(m, generic_poses(m, 1)[0], site_ids)
    order = [(i, 2) for i in range(len(site_ids))]
    order += [(i, a) for a in axes if a != 2 for i in range(len(site_ids))]
    kept: list[tuple[int, int]] = []
    rows: list[np.ndarray] = []
    for i, a in order:
        trial = np.array([*rows, jacs[i][a]])
        sv = np.linalg.svd(trial, compute_uv=False)
        if sv[-1] > RANK_TOL * max(sv[0], 1.0):
            kept.append((i, a))
            rows.append(jacs[i][a])
    return kept


def contact_variables(problem: Problem, layout: Layout) -> ContactVariables | None:
    """The forces' symbols and bounds on this mesh; None for a contact-free problem."""
    contact = problem.contact
    if contact is None:
        return None
    model = problem.model
    kin = model.kinematics
    site_ids = tuple(kin.site_names.index(s) for s in contact.sites)
    sched = point_schedule(contact, problem.phases, layout.t, layout.is_node, layout.partitions)
    axes = planar_axes(model, site_ids)
    nsite, npts = len(site_ids), layout.npts
    mass = float(model.mj.body_mass[1:].sum())
    weight = mass * float(np.linalg.norm(model.mj.opt.gravity))
    if not weight > 0:
        raise ValueError("contact needs weight: the model's mass or gravity is zero")
    lo = np.zeros((npts, nsite, 3))
    hi = np.zeros((npts, nsite, 3))
    for a in axes:
        if a == 2:
            hi[:, :, 2] = np.where(sched.active, np.inf, 0.0)
        else:
            lo[:, :, a] = np.where(sched.active, -np.inf, 0.0)
            hi[:, :, a] = np.where(sched.active, np.inf, 0.0)
    return ContactVariables(
        force=ca.MX.sym("force", 3 * nsite, npts),
        weight=weight,
        schedule=sched,
        site_ids=site_ids,
        free_axes=axes,
        lbx=lo.reshape(npts, 3 * nsite).ravel(),  # column k of force = point k
        ubx=hi.reshape(npts, 3 * nsite).ravel(),
    )


def qfrc_contact(model: Model, site_ids: tuple[int, ...]) -> ca.Function:
    """(q (nq,), f (3 nsite,) N, world axes) -> sum_c J_c(q)^T f_c (nv,), N or N.m: the
    generalised force of point forces at the sites (exact CasADi derivatives)."""
    kin = model.kinematics
    q = ca.SX.sym("q", kin.nq)
    f = ca.SX.sym("f", 3 * len(site_ids))
    pos = kin.site_positions(q)[:, list(site_ids)]
    return ca.Function("qfrc_contact", [q, f], [ca.jtimes(ca.vec(pos), q, f, True)])


def site_functions(model: Model, site_ids: tuple[int, ...]) -> tuple[ca.Function, ca.Function]:
    """(q -> (3, nsite) positions, m) and ((q, v) -> (3, nsite) velocities, m/s)."""
    kin = model.kinematics
    q, v = ca.SX.sym("q", kin.nq), ca.SX.sym("v", kin.nq)
    pos = kin.site_positions(q)[:, list(site_ids)]
    vel = ca.reshape(ca.jtimes(ca.vec(pos), q, v), 3, len(site_ids))
    return (
        ca.Function("contact_sites", [q], [pos]),
        ca.Function("contact_site_velocities", [q, v], [vel]),
    )


def planar_qfrc_contact(sym, site_ids: tuple[int, ...]) -> ca.Function:
    """As qfrc_contact, from the symbolic backend's own planar geometry (x, z of the sites,
    `dynamics.symbolic`): the force's y component does no work in the x-z plane."""
    q = ca.SX.sym("q", sym.nq)
    f = ca.SX.sym("f", 3 * len(site_ids))
    xz = sym.site_positions(q)[:, list(site_ids)]  # (2, nsite)
    fx, fz = f[0::3], f[2::3]
    work = ca.dot(xz[0, :].T, fx) + ca.dot(xz[1, :].T, fz)
    return ca.Function("planar_qfrc_contact", [q, f], [ca.gradient(work, q)])
