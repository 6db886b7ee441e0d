"""What MuJoCo's contacts did at the plan's contact sites, and the per-site contact report.

A contact site is a MuJoCo site at the bottom of a foot; MuJoCo's contacts are between geoms.
Every contact between the floor and a geom of a body that carries contact sites is assigned to
the site of that body nearest to the contact point; its force (`mj_contactForce`, in the
contact frame: normal, then two tangents) is rotated to world axes with the contact frame and
signed as the floor's force on the site's body. Contacts of the floor with bodies that carry no
site (a knee, a torso) are unplanned: their total force is kept apart.

The report compares a contact replay (`contact_replay.track_contact`) with its plan per site:
take-off and landing times (with single-step chatter told apart from flight), largest
penetration, footprint slip during stance, and the RMS force error relative to the weight m g,
per physics step and averaged over the plan's intervals. Lengths m, forces N (world axes),
times s.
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


CLEARANCE_M = 1e-4  # a break in contact is a flight when the site rises this far (m)


@dataclass(frozen=True)
class SiteReport:
    """One contact site in the replay vs the plan (times s, lengths m, forces share of m g).

    MuJoCo's stiff soft contact breaks for single steps while the load moves between sites
    (micrometre vibrations: measured on a squatting hopper, the same share of steps at a
    quarter of the step and with any integrator); a break counts as a flight only when the
    site rises CLEARANCE_M above the floor (10x the hopper's resting penetration), otherwise
    as chatter, and stance (for slip) spans chatter.
    """

    site: str
    takeoff_s: tuple[float, ...]  # replay: first state without contact of each flight
    landing_s: tuple[float, ...]  # replay: first state in contact after each flight
    planned_takeoff_s: tuple[float, ...]
    planned_landing_s: tuple[float, ...]
    chatter_count: int  # breaks in contact that are not flights
    chatter_s: float  # their total duration
    max_penetration_m: float
    max_slip_m: float  # horizontal drift of the site within one stance
    # RMS over the physics steps of |f_replay - f_plan| / (m g): MuJoCo's mean force over the
    # step (impulse / dt) when the replay recorded its impulses, else its force at the state
    force_rms_of_weight: float
    interval_force_rms_of_weight: float  # the same for forces averaged over each interval


@dataclass(frozen=True)
class ContactReport:
    """The per-site report and the whole-body numbers of one contact replay."""

    sites: tuple[SiteReport, ...]
    weight_n: float  # m g
    force_rms_of_weight: float  # RMS over steps and sites of |f_replay - f_plan| / (m g)
    interval_force_rms_of_weight: float  # the same for forces averaged over each interval
    net_force_rms_of_weight: float  # as force_rms for the sum over sites (split-insensitive)
    max_unplanned_force_n: float  # floor force on bodies without sites
    final_position_error_m: float  # largest |error| of a position dof at the end
    final_angle_error_deg: float  # largest |error| of an angle dof at the end
    interval_s: float  # the averaging interval (the plan's mesh step h, or the physics step)

    def to_dict(self) -> dict:
        """JSON-ready report (the fields above; per site a dict of SiteReport's fields)."""
        out = {k: v for k, v in self.__dict__.items() if k != "sites"}
        out["sites"] = [
            {k: list(v) if isinstance(v, tuple) else v for k, v in s.__dict__.items()}
            for s in self.sites
        ]
        return out


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of every run of True in a 1-D mask."""
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    starts, stops = np.flatnonzero(edges > 0).tolist(), np.flatnonzero(edges < 0).tolist()
    return list(zip(starts, stops, strict=True))


@dataclass(frozen=True)
class _Phases:
    takeoff: tuple[float, ...]
    landing: tuple[float, ...]
    chatter: int
    chatter_steps: int
    stance: np.ndarray  # (n + 1,) bool, contact with chatter breaks filled in


def _phases(t: np.ndarray, on: np.ndarray, height: np.ndarray, clearance: float) -> _Phases:
    takeoff, landing, chatter, steps = [], [], 0, 0
    stance = on.copy()
    for a, b in _runs(~on):
        seen = height[a:b][np.isfinite(height[a:b])]
        if not seen.size:  # a diverged replay's NaN states: neither a flight nor chatter
            continue
        if seen.max() >= clearance:
            if a > 0:
                takeoff.append(float(t[a]))
            if b < len(on):
                landing.append(float(t[b]))
        elif 0 < a and b < len(on):  # a break inside a stance
            chatter += 1
            steps += b - a
            stance[a:b] = True
    return _Phases(tuple(takeoff), tuple(landing), chatter, steps, stance)


def _max_slip(pos: np.ndarray, stance: np.ndarray) -> float:
    """Largest horizontal distance of the site from where its stance began."""
    worst = 0.0
    for a, b in _runs(stance):
        drift = np.linalg.norm(pos[a:b, :2] - pos[a, :2], axis=1)
        worst = max(worst, float(np.nanmax(drift, initial=0.0)))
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


def _rms(err: np.ndarray, axis) -> np.ndarray:
    """RMS of the vector norm over the last axis of err, over the given axes."""
    return np.sqrt(np.mean(np.sum(err**2, axis=-1), axis=axis))


def _interval_means(x: np.ndarray, blocks: int, window: int) -> np.ndarray:
    """(blocks, ...) the means of x (blocks * window, ...) over consecutive windows."""
    return x.reshape(blocks, window, *x.shape[1:]).mean(axis=1)


def contact_report(
    m: mujoco.MjModel,
    ref: ContactReference,
    tracking: ContactTracking,
    planned_events: Mapping[str, tuple[tuple[float, ...], tuple[float, ...]]] | None = None,
    *,
    interval_s: float | None = None,
    clearance_m: float = CLEARANCE_M,
) -> ContactReport:
    """The per-site report of a contact replay (see module docstring and SiteReport).

    Args:
        m: the contact model the replay ran on.
        ref: the replayed reference.
        tracking: the replay (`track_contact`).
        planned_events: site -> (take-off times, landing times) of the plan's phases, s.
        interval_s: the plan's mesh step h: forces are also compared as averages over each
            interval (the momentum a plan's force carries, which single-step chatter does
            not change); None: over each physics step. MuJoCo's forces are its impulses over
            the physics steps / dt when the replay recorded them (`step_impulse`).
        clearance_m: how high a site must rise for a break in contact to be a flight, m.
    """
    weight = float(mujoco.mj_getTotalmass(m) * np.linalg.norm(m.opt.gravity))
    dt = float(ref.t[1] - ref.t[0])
    window = max(1, round(interval_s / dt)) if interval_s else 1
    if tracking.site_impulse is not None:
        # MuJoCo's mean force over each step, from the impulse its integrator applied
        # (step_impulse; with RK4 the first-stage force is not the step's mean), against the
        # plan's at the step's start (its impulses are spread over their step)
        err = tracking.site_impulse / dt - ref.contact_force[:-1]  # (n, nsites, 3)
    else:
        err = tracking.site_force - ref.contact_force  # (n + 1, nsites, 3), at the states
    blocks = (len(ref.t) - 1) // window
    # the force of step k acts over step k: interval j is steps j w .. (j + 1) w - 1
    mean_err = _interval_means(err[: blocks * window], blocks, window)
    finite = bool(np.isfinite(err).all()) and len(err) > 0
    per_site = _rms(err, 0) / weight if finite else np.full(len(ref.sites), math.inf)
    per_interval = (
        _rms(mean_err, 0) / weight if finite and blocks else np.full(len(ref.sites), math.inf)
    )
    floor_z = float(m.geom_pos[SiteContacts(m, ref.sites).floor, 2])
    reports = []
    for i, s in enumerate(ref.sites):
        on = tracking.in_contact[:, i]
        ph = _phases(tracking.t, on, tracking.site_pos[:, i, 2] - floor_z, clearance_m)
        plan_off, plan_on = (planned_events or {}).get(s, ((), ()))
        reports.append(
            SiteReport(
                site=s,
                takeoff_s=ph.takeoff,
                landing_s=ph.landing,
                planned_takeoff_s=tuple(plan_off),
                planned_landing_s=tuple(plan_on),
                chatter_count=ph.chatter,
                chatter_s=ph.chatter_steps * dt,
                max_penetration_m=float(np.nanmax(tracking.penetration[:, i], initial=0.0)),
                max_slip_m=_max_slip(tracking.site_pos[:, i], ph.stance),
                force_rms_of_weight=float(per_site[i]),
                interval_force_rms_of_weight=float(per_interval[i]),
            )
        )
    final = tracking.deviation[-1]
    angle = position_angle_dofs(m)
    done = bool(np.isfinite(final).all())
    return ContactReport(
        sites=tuple(reports),
        weight_n=weight,
        force_rms_of_weight=float(_rms(err, (0, 1)) / weight) if finite else math.inf,
        interval_force_rms_of_weight=float(_rms(mean_err, (0, 1)) / weight)
        if finite and blocks
        else math.inf,
        net_force_rms_of_weight=float(_rms(err.sum(axis=1), 0) / weight) if finite else math.inf,
        max_unplanned_force_n=float(np.nanmax(tracking.unplanned_n, initial=0.0)),
        final_position_error_m=float(np.abs(final[~angle]).max(initial=0.0)) if done else math.inf,
        final_angle_error_deg=float(np.degrees(np.abs(final[angle]).max(initial=0.0)))
        if done
        else math.inf,
        interval_s=window * dt,
    )
