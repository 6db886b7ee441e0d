"""The contact judge's own error at the stance sites, and what a flight carries from it.

MuJoCo holds a contact through its constraint acceleration, J qacc = a_ref = -b (J v) - k r
(from solref and solimp: b = 2 / (dmax timeconst), dmax = solimp[1]; a negative solref gives
b = -solref[1] / dmax), not through the contact point's whole acceleration J qacc + J'v. A plan
pins its stance sites, J qacc + J'v = 0, so where its motion has a J'v (a foot pivoting on a
point: the centripetal and Coriolis terms of the chain) the replay's site cannot stay put: its
velocity settles at J'v / b, the drift. Measured on the hopper's toe-off (the foot pivoting on
its toe at 1-6 rad/s, J'v up to 11 m/s^2 at the toe): the toe slid back 1.76 mm in the 0.1 s
toe stance with a friction ratio of 0.1-0.4, open loop and stabilised alike, with a 1 mm or a
0.1 mm sphere, with noslip, elliptic cones and any solimp; the slide halved with the time
constant (1.76 / 0.92 / 0.47 / 0.23 mm at 5 / 2.5 / 1.25 / 0.625 ms), and J'v / b along the plan
matched the slide's speed (1, 10, 26 mm/s at 0.52, 0.55, 0.58 s).

`predicted_drift` evaluates J'v / b along the plan at every physics step where a site is in a
planned stance: the slide MuJoCo's contact itself adds to any replay of this plan. `launches`
measures, for every planned flight, how far the replay's centre of mass is off the plan's at the
take-off (velocity) and at the planned landing (position): with no floor force the centre of
mass is ballistic, so nothing done in flight corrects it, and a plan that sets its feet down
with zero velocity (tangentially) turns a height error d into a delay of about sqrt(2 d / a), a
the foot's planned deceleration. Lengths m, speeds m/s, world axes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from ..phases import boundaries
from ..solution import Solution
from .contact_sites import floor_geom, site_ids

if TYPE_CHECKING:
    from .contact_replay import ContactReference, ContactTracking


def damping_rate(m: mujoco.MjModel, geom: int) -> float:
    """b (1/s) of a contact of `geom` with the floor: the rate at which MuJoCo's reference
    acceleration damps the contact's velocity (the geom's solref and solimp, which the contact
    model sets on every geom that can touch)."""
    ref, dmax = m.geom_solref[geom], float(m.geom_solimp[geom, 1])
    if ref[0] > 0:
        return 2.0 / (dmax * float(ref[0]))
    return -float(ref[1]) / dmax


def site_geom(m: mujoco.MjModel, site: int) -> int:
    """The geom of the site's body nearest the site that can touch the floor."""
    floor = floor_geom(m)
    body = m.site_bodyid[site]
    best, near = -1, np.inf
    for g in np.flatnonzero(m.geom_bodyid == body):
        touches = floor is not None and (
            (m.geom_contype[g] & m.geom_conaffinity[floor])
            or (m.geom_contype[floor] & m.geom_conaffinity[g])
        )
        dist = float(np.linalg.norm(m.geom_pos[g] - m.site_pos[site]))
        if touches and dist < near:
            best, near = int(g), dist
    if best < 0:
        raise ValueError(f"site {site} has no geom that touches the floor on its body")
    return best


@dataclass(frozen=True, eq=False)
class DriftPrediction:
    """J'v / b along the plan at the stance sites (zero off their planned stances).

    Attributes:
        t: (n + 1,) s. velocity: (n + 1, nsites, 3) predicted drift velocity, m/s, world.
        sites: the contact sites. rate: (nsites,) b of each site's contact, 1/s.
        stance_drift_m: (nsites,) the largest horizontal drift over one planned stance,
            integral of the horizontal drift speed, m.
    """

    t: np.ndarray
    velocity: np.ndarray
    sites: tuple[str, ...]
    rate: np.ndarray
    stance_drift_m: np.ndarray

    @property
    def max_speed(self) -> np.ndarray:
        """(nsites,) the largest horizontal drift speed, m/s."""
        return np.linalg.norm(self.velocity[..., :2], axis=-1).max(axis=0)

    def to_dict(self) -> dict:
        """validation.json's contact "drift" block: per site b (1/s), the largest drift speed
        (m/s) and the largest drift over one planned stance (m)."""
        return {
            s: {
                "contact_damping_per_s": float(self.rate[i]),
                "max_speed_mps": float(self.max_speed[i]),
                "max_stance_drift_m": float(self.stance_drift_m[i]),
            }
            for i, s in enumerate(self.sites)
        }


def predicted_drift(m: mujoco.MjModel, ref: ContactReference) -> DriftPrediction:
    """J'v / b at every planned stance state of ref (a site is in stance where its planned
    normal force is > 0), on the contact model m."""
    ids = site_ids(m, ref.sites)
    rate = np.array([damping_rate(m, site_geom(m, int(s))) for s in ids])
    on = np.asarray(ref.contact_force)[..., 2] > 0  # (n + 1, nsites)
    d = mujoco.MjData(m)
    vel = np.zeros((len(ref.t), len(ids), 3))
    jdot = np.zeros((3, m.nv))
    for k in np.flatnonzero(on.any(axis=1)):
        d.qpos[:], d.qvel[:] = ref.qpos[k], ref.qvel[k]
        mujoco.mj_forward(m, d)
        for i, s in enumerate(ids):
            if on[k, i]:
                body = int(m.site_bodyid[s])
                mujoco.mj_jacDot(m, d, jdot, None, d.site_xpos[s], body)
                vel[k, i] = jdot @ d.qvel / rate[i]
    speed = np.linalg.norm(vel[..., :2], axis=-1)
    dt = np.diff(ref.t)
    drift = np.zeros(len(ids))
    for i in range(len(ids)):
        run = 0.0
        for k in range(len(dt)):
            run = run + 0.5 * (speed[k, i] + speed[k + 1, i]) * dt[k] if on[k, i] else 0.0
            drift[i] = max(drift[i], run)
    return DriftPrediction(np.array(ref.t), vel, tuple(ref.sites), rate, drift)


def drift_timeconst(pred: DriftPrediction, timeconst: float, allowed_m: float) -> float | None:
    """The solref time constant (s) at which the predicted drift over every planned stance is at
    most allowed_m, from a prediction `pred` made at `timeconst` (the drift is J'v / b, and b =
    2 / (dmax timeconst): proportional to the time constant); None when it already is."""
    worst = float(pred.stance_drift_m.max(initial=0.0))
    if worst <= allowed_m:
        return None
    return timeconst * allowed_m / worst * (1 - 1e-6)


def _com(m: mujoco.MjModel, d: mujoco.MjData, q, v) -> tuple[np.ndarray, np.ndarray]:
    d.qpos[:], d.qvel[:] = q, v
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    jac = np.zeros((3, m.nv))
    mujoco.mj_jacSubtreeCom(m, d, jac, 0)
    return d.subtree_com[0].copy(), jac @ np.asarray(v)


def launches(
    sol: Solution, m: mujoco.MjModel, ref: ContactReference, st: ContactTracking
) -> tuple[dict, ...]:
    """Per planned flight: the replay's centre-of-mass velocity minus the plan's at the take-off
    (m/s, world) and its position minus the plan's at the planned landing (m, world)."""
    b = boundaries(sol.phases)
    dt = float(m.opt.timestep)
    d = mujoco.MjData(m)
    out = []
    for i, ph in enumerate(sol.phases):
        if ph.kind != "flight":
            continue
        k0 = min(round(b[i] / dt), len(ref.t) - 1)
        k1 = min(round(b[i + 1] / dt), len(ref.t) - 1)
        if not (np.isfinite(st.qpos[k0]).all() and np.isfinite(st.qpos[k1]).all()):
            continue
        _, v_plan = _com(m, d, ref.qpos[k0], ref.qvel[k0])
        _, v_got = _com(m, d, st.qpos[k0], st.qvel[k0])
        c_plan, _ = _com(m, d, ref.qpos[k1], ref.qvel[k1])
        c_got, _ = _com(m, d, st.qpos[k1], st.qvel[k1])
        out.append(
            {
                "start_s": float(b[i]),
                "end_s": float(b[i + 1]),
                "com_velocity_error_mps": (v_got - v_plan).tolist(),
                "com_position_error_at_landing_m": (c_got - c_plan).tolist(),
            }
        )
    return tuple(out)
