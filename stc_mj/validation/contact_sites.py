"""What MuJoCo's contacts did at the plan's contact sites, and the per-site contact report.

A contact site is a MuJoCo site at the bottom of a foot; MuJoCo's contacts are between geoms.
Every contact between the floor and a geom of a body that carries contact sites is assigned to
the site of that body nearest to the contact point; its force (`mj_contactForce`, in the
contact frame: normal, then two tangents) is rotated to world axes with the contact frame and
signed as the floor's force on the site's body. Contacts of the floor with bodies that carry no
site (a knee, a torso) are unplanned: their total force is kept apart.

The report compares a contact replay (`contact_replay.track_contact`) with its plan per site:
take-off and landing times, largest penetration, footprint slip while in contact, and the RMS
force error relative to the weight m g. Lengths m, forces N (world axes), times s.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import mujoco
import numpy as np

if TYPE_CHECKING:
    from .contact_replay import ContactReference, ContactTracking

_UP_TOL = 1e-9  # a plane's normal counts as +z when within this of (0, 0, 1)


def floor_geom(m: mujoco.MjModel) -> int | None:
    """Id of the floor: the first plane geom on the world body with normal +z; None if none."""
    for g in range(m.ngeom):
        if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE or m.geom_bodyid[g] != 0:
            continue
        mat = np.empty(9)
        mujoco.mju_quat2Mat(mat, m.geom_quat[g])
        if np.allclose(mat.reshape(3, 3)[:, 2], (0.0, 0.0, 1.0), atol=_UP_TOL):
            return g
    return None


def site_ids(m: mujoco.MjModel, sites: tuple[str, ...]) -> np.ndarray:
    """(nsites,) MuJoCo ids of the named sites (ValueError for an unknown name)."""
    ids = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s) for s in sites], int)
    if (ids < 0).any():
        raise ValueError(f"unknown site(s) {[s for s, i in zip(sites, ids, strict=True) if i < 0]}")
    return ids


@dataclass(frozen=True, eq=False)
class SiteSample:
    """Contacts at one state: force (nsites, 3) N world, the floor's on each site; penetration
    (nsites,) m, deepest of the site's contacts (0 without one); in_contact (nsites,) bool;
    pos (nsites, 3) m, the sites' positions; unplanned_n, the norm of the total floor force on
    bodies without sites."""

    force: np.ndarray
    penetration: np.ndarray
    in_contact: np.ndarray
    pos: np.ndarray
    unplanned_n: float


@dataclass(frozen=True, eq=False)
class SiteContacts:
    """The contact sites of a contact model, resolved once; `measure` reads MjData after a
    forward pass (contacts and constraint forces of the state in it)."""

    m: mujoco.MjModel
    sites: tuple[str, ...]
    ids: np.ndarray = field(init=False)
    floor: int = field(init=False)

    def __post_init__(self) -> None:
        g = floor_geom(self.m)
        if g is None:
            raise ValueError("the contact model has no floor plane (see contact_model)")
        object.__setattr__(self, "ids", site_ids(self.m, self.sites))
        object.__setattr__(self, "floor", g)

    def measure(self, d: mujoco.MjData) -> SiteSample:
        """Per-site forces, penetrations and contact flags at d's state (see SiteSample)."""
        m, ids = self.m, self.ids
        n = len(ids)
        force = np.zeros((n, 3))
        depth = np.zeros(n)
        touching = np.zeros(n, bool)
        pos = d.site_xpos[ids].copy()
        unplanned = np.zeros(3)
        f6 = np.empty(6)
        body_of_site = m.site_bodyid[ids]
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(c.geom[0]), int(c.geom[1])
            if self.floor not in (g1, g2) or c.exclude != 0 or c.efc_address < 0:
                continue
            other = g2 if g1 == self.floor else g1
            mujoco.mj_contactForce(m, d, i, f6)
            # mj_contactForce is geom1's force on geom2 in the contact frame (rows: axes)
            world = c.frame.reshape(3, 3).T @ f6[:3] * (1.0 if other == g2 else -1.0)
            mine = np.flatnonzero(body_of_site == m.geom_bodyid[other])
            if mine.size == 0:
                unplanned += world
                continue
            k = mine[np.argmin(np.linalg.norm(pos[mine] - c.pos, axis=1))]
            force[k] += world
            depth[k] = max(depth[k], -float(c.dist))
            touching[k] = True
        return SiteSample(force, depth, touching, pos, float(np.linalg.norm(unplanned)))


@dataclass(frozen=True)
class SiteReport:
    """One contact site in the replay vs the plan (times s, lengths m, force share of m g)."""

    site: str
    takeoff_s: tuple[float, ...]  # replay: first state without contact after a stance
    landing_s: tuple[float, ...]  # replay: first state in contact after a flight
    planned_takeoff_s: tuple[float, ...]
    planned_landing_s: tuple[float, ...]
    max_penetration_m: float
    max_slip_m: float  # horizontal drift of the site within one stretch of contact
    force_rms_of_weight: float  # RMS over time of |f_replay - f_plan| / (m g)


@dataclass(frozen=True)
class ContactReport:
    """The per-site report and the whole-body numbers of one contact replay."""

    sites: tuple[SiteReport, ...]
    weight_n: float  # m g
    force_rms_of_weight: float  # RMS over time and sites of |f_replay - f_plan| / (m g)
    net_force_rms_of_weight: float  # the same for the sum over sites (split-insensitive)
    max_unplanned_force_n: float  # floor force on bodies without sites
    final_position_error_m: float  # largest |error| of a position coordinate at the end
    final_angle_error_deg: float  # largest |error| of an angle coordinate at the end

    def to_dict(self) -> dict:
        """JSON-ready report (the fields above; per site a dict of SiteReport's fields)."""
        out = {k: v for k, v in self.__dict__.items() if k != "sites"}
        out["sites"] = [dict(s.__dict__) for s in self.sites]
        for s in out["sites"]:
            for k, v in s.items():
                if isinstance(v, tuple):
                    s[k] = list(v)
        return out


def _events(t: np.ndarray, on: np.ndarray) -> tuple[tuple[float, ...], tuple[float, ...]]:
    change = np.diff(on.astype(int))
    takeoff = tuple(float(x) for x in t[1:][change < 0])
    landing = tuple(float(x) for x in t[1:][change > 0])
    return takeoff, landing


def _max_slip(pos: np.ndarray, on: np.ndarray) -> float:
    """Largest horizontal distance of the site from where a stretch of contact began."""
    worst, start = 0.0, None
    for k in range(len(on)):
        if not on[k]:
            start = None
            continue
        if start is None:
            start = pos[k, :2]
        worst = max(worst, float(np.linalg.norm(pos[k, :2] - start)))
    return worst


def position_angle_dofs(m: mujoco.MjModel) -> np.ndarray:
    """(nv,) True where a dof is an angle (hinge, ball, a free joint's rotation)."""
    angle = np.zeros(m.nv, bool)
    for j in range(m.njnt):
        adr, kind = int(m.jnt_dofadr[j]), m.jnt_type[j]
        if kind == mujoco.mjtJoint.mjJNT_HINGE:
            angle[adr] = True
        elif kind == mujoco.mjtJoint.mjJNT_BALL:
            angle[adr : adr + 3] = True
        elif kind == mujoco.mjtJoint.mjJNT_FREE:
            angle[adr + 3 : adr + 6] = True
    return angle


def contact_report(
    m: mujoco.MjModel,
    ref: ContactReference,
    tracking: ContactTracking,
    planned_events: Mapping[str, tuple[tuple[float, ...], tuple[float, ...]]] | None = None,
) -> ContactReport:
    """The per-site report of a contact replay (see module docstring).

    planned_events: site -> (take-off times, landing times) of the plan's phases, s.
    """
    weight = float(mujoco.mj_getTotalmass(m) * np.linalg.norm(m.opt.gravity))
    err = tracking.site_force - ref.contact_force  # (n + 1, nsites, 3)
    valid = np.isfinite(err).all(axis=(1, 2))
    err = err[valid]
    per_site = np.sqrt(np.mean(np.sum(err**2, axis=-1), axis=0)) / weight if err.size else None
    reports = []
    for i, s in enumerate(ref.sites):
        takeoff, landing = _events(tracking.t, tracking.in_contact[:, i])
        plan_off, plan_on = (planned_events or {}).get(s, ((), ()))
        reports.append(
            SiteReport(
                site=s,
                takeoff_s=takeoff,
                landing_s=landing,
                planned_takeoff_s=tuple(plan_off),
                planned_landing_s=tuple(plan_on),
                max_penetration_m=float(np.nanmax(tracking.penetration[:, i], initial=0.0)),
                max_slip_m=_max_slip(tracking.site_pos[:, i], tracking.in_contact[:, i]),
                force_rms_of_weight=float(per_site[i]) if per_site is not None else math.inf,
            )
        )
    total = np.sqrt(np.mean(np.sum(err**2, axis=-1))) / weight if err.size else math.inf
    net = err.sum(axis=1)
    net_rms = np.sqrt(np.mean(np.sum(net**2, axis=-1))) / weight if err.size else math.inf
    final = tracking.deviation[-1]
    angle = position_angle_dofs(m)
    finite = bool(np.isfinite(final).all())
    return ContactReport(
        sites=tuple(reports),
        weight_n=weight,
        force_rms_of_weight=float(total),
        net_force_rms_of_weight=float(net_rms),
        max_unplanned_force_n=float(np.nanmax(tracking.unplanned_n, initial=0.0)),
        final_position_error_m=float(np.abs(final[~angle]).max(initial=0.0))
        if finite
        else math.inf,
        final_angle_error_deg=float(np.degrees(np.abs(final[angle]).max(initial=0.0)))
        if finite
        else math.inf,
    )
