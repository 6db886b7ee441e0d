"""The model a contact plan is judged on: MuJoCo's soft contact switched on and resolved.

A plan with contact phases is solved contact-free, with an explicit force per contact site; its
judge replays it with MuJoCo's own contacts. `contact_model` builds that replay model from the
model as written and states every choice in a JSON-ready dict:

- margin and gap 0 on every geom that can touch (a pair's margin is the sum of its geoms'; a
  positive margin makes a resting foot hover or, started on the floor, bounce);
- solref (timeconst, dampratio) read as two time constants (MuJoCo: damping b = 2 / (dmax
  timeconst), stiffness k = 1 / (dmax timeconst dampratio)^2): the spring's, timeconst x
  dampratio = 0.4 h (h the plan's mesh step), and the damping's, timeconst, at most h / 5 and
  smaller where the plan needs it (`damping_timeconst`, from `contact_drift`: MuJoCo's contact
  lets a stance site drift at J'v / b, so b must be large where a foot pivots). The hopper's hop,
  measured: with (h / 5, 1), the earlier default, its feet slid 10-11.5 mm, its contacts broke
  for single steps 35-48 times and its stabilised replay depended on the step (12.5 cm at half
  of it); a spring of h / 5 with the damping of 0.5 ms chattered 89-119 times, one of 0.4 h
  none, one of 0.8 h sank 40% deeper and landed later. A solref the model's MJCF states itself
  is kept (and the reported time constant is the smallest among the touching geoms');
- a physics timestep that divides h exactly, at most h / 20, timeconst / 2 (MuJoCo's rule for
  a stable soft constraint: b dt ~ 1) and the model's own; the model's integrator;
- a floor plane at z = floor when the model has none (an upward plane on the world body), with
  the lowest priority so that its contacts take the touching geom's solref and friction.

It also gives what a stance needs: the controls and contact forces of a pose in motion with the
sites on the floor (`stance_inverse`; at rest `stance_statics`), and the resting penetration at
which MuJoCo's soft contact carries them (`resting_offset`; a reference must be lowered by it,
see `contact_replay.ContactReference`). Lengths m, forces N (world axes), controls in ctrl units.
"""

from __future__ import annotations

import copy
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.optimize import root_scalar

from ..contacts import contact_pairs, contacts_disabled, vertical_base_dof
from ..model import Model
from .contact_sites import SiteContacts, floor_geom, site_ids

TIMECONST_PER_H = 0.2  # solref time constant (the damping's) at most this share of h
SPRING_PER_H = 0.4  # the spring's time constant (timeconst x dampratio), share of h
MIN_TIMECONST_PER_H = 0.01  # the damping's time constant at least this share of h (cost)
STEPS_PER_TIMECONST = 2  # physics steps per solref time constant, at least
STEPS_PER_H = 20  # physics steps per mesh interval, at least
FLOOR_NAME = "stc_floor"  # name of the floor plane added to a model without one
_DEFAULT_SOLREF = (0.02, 1.0)  # MuJoCo's default geom solref


def _states_solref(model: Model, geoms: np.ndarray) -> bool:
    """True when the model's MJCF sets solref on a geom or pair (or, without MJCF text, when a
    touching geom's solref is not MuJoCo's default)."""
    if model.xml:
        root = ET.fromstring(model.xml)
        return any("solref" in el.attrib for el in root.iter() if el.tag in ("geom", "pair"))
    m = model.written
    own = ~np.all(np.isclose(m.geom_solref[geoms], _DEFAULT_SOLREF), axis=1)
    return bool(own.any() or m.npair)


def _with_floor(model: Model, floor: float) -> mujoco.MjModel:
    if not model.xml:
        raise ValueError(
            "the model has no floor plane and no MJCF text to add one to (it was loaded as a "
            "compiled MjModel); load it from its MJCF file"
        )
    spec = mujoco.MjSpec.from_string(model.xml)
    spec.worldbody.add_geom(
        name=FLOOR_NAME, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1], pos=[0, 0, floor]
    )
    return spec.compile()


def contact_model(
    model: Model,
    h: float,
    sites: tuple[str, ...],
    floor: float,
    damping_timeconst: float | None = None,
) -> tuple[mujoco.MjModel, dict]:
    """The replay model with contacts on (see module docstring) and its settings.

    Args:
        model: the planned model; its `written` view (contacts as the file sets them) is used.
        h: the plan's mesh step, s.
        sites: the contact sites (MuJoCo site names).
        floor: the floor's height, m (world z).
        damping_timeconst: the solref time constant the plan's stances need (s; None: h / 5),
            kept within [MIN_TIMECONST_PER_H h, TIMECONST_PER_H h]; unused where the model
            states its own solref.

    Returns:
        (the contact model, a JSON-ready dict of its contact settings).

    Raises:
        ValueError: contacts disabled by the model, an unknown site, a floor plane at another
            height, h not positive.
    """
    if not (math.isfinite(h) and h > 0):
        raise ValueError(f"the mesh step h must be > 0 s (got {h})")
    written = model.written
    if contacts_disabled(written):
        raise ValueError("the model disables contacts itself: a contact replay would ignore them")
    unknown = [s for s in sites if mujoco.mj_name2id(written, mujoco.mjtObj.mjOBJ_SITE, s) < 0]
    if unknown or not sites:
        raise ValueError(
            f"contact sites {unknown or '()'} not in the model "
            f"(its sites: {', '.join(model.site_names)})"
        )
    g_floor = floor_geom(written)
    added = g_floor is None
    if added:
        m = _with_floor(model, floor)
        g_floor = floor_geom(m)
        assert g_floor is not None
    else:
        m = copy.copy(written)
        height = float(m.geom_pos[g_floor, 2])
        if abs(height - floor) > 1e-9:
            raise ValueError(
                f"the model's floor plane is at z = {height:.9g} m, the plan's at {floor:.9g} m"
            )
    geom = mujoco.mjtObj.mjOBJ_GEOM
    touching = sorted(
        {mujoco.mj_name2id(m, geom, n) for pair in contact_pairs(m) for n in pair} - {-1}
    )
    ids = np.array(touching, int)
    m.geom_margin[ids] = 0.0
    m.geom_gap[ids] = 0.0
    m.pair_margin[:] = 0.0
    m.pair_gap[:] = 0.0
    own = _states_solref(model, ids)
    if added:  # below every geom's priority: its pairs take the other geom's solref, friction
        m.geom_priority[g_floor] = int(m.geom_priority.min()) - 1
    if own:
        # A pair mixes its geoms' solref (weights solmix): the smallest time constant among
        # the touching geoms bounds every pair's from below, and the step must resolve it.
        kept = ids[ids != g_floor] if added else ids
        timeconst = float(m.geom_solref[kept, 0].min())
        dampratio = float(m.geom_solref[kept, 1].min())
    else:
        timeconst = TIMECONST_PER_H * h
        if damping_timeconst is not None:
            timeconst = min(timeconst, max(damping_timeconst, MIN_TIMECONST_PER_H * h))
        dampratio = SPRING_PER_H * h / timeconst
        m.geom_solref[ids] = (timeconst, dampratio)
        m.pair_solref[:] = (timeconst, dampratio)
    dt_max = min(written.opt.timestep, h / STEPS_PER_H)
    if timeconst > 0:  # a negative solref is (-stiffness, -damping): no time constant
        dt_max = min(dt_max, timeconst / STEPS_PER_TIMECONST)
    steps = max(1, math.ceil(h / dt_max - 1e-9))
    m.opt.timestep = h / steps
    settings = {
        "timeconst_s": timeconst,
        "dampratio": dampratio,
        "solref_from_model": own,
        "timestep_s": h / steps,
        "steps_per_interval": steps,
        "integrator": mujoco.mjtIntegrator(m.opt.integrator).name.removeprefix("mjINT_"),
        "margin_m": 0.0,
        "gap_m": 0.0,
        "floor_z_m": floor,
        "floor_added": added,
        "floor_geom": mujoco.mj_id2name(m, geom, g_floor) or f"#{g_floor}",
        "contact_geoms": [mujoco.mj_id2name(m, geom, g) or f"#{g}" for g in touching],
        "sites": list(sites),
    }
    return m, settings


def actuator_matrix(m: mujoco.MjModel, d: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """(qfrc at ctrl 0 (nv,), d qfrc / d ctrl (nv, nu)) at d's state, for actuators whose force
    is affine in ctrl (motors, the lamp's springs): columns from unit controls, exact."""
    saved = d.ctrl.copy()
    d.ctrl[:] = 0.0
    mujoco.mj_fwdActuation(m, d)
    base = d.qfrc_actuator.copy()
    cols = np.empty((m.nv, m.nu))
    for j in range(m.nu):
        d.ctrl[:] = 0.0
        d.ctrl[j] = 1.0
        mujoco.mj_fwdActuation(m, d)
        cols[:, j] = d.qfrc_actuator - base
    d.ctrl[:] = saved
    mujoco.mj_fwdActuation(m, d)
    return base, cols


def stance_inverse(
    m: mujoco.MjModel,
    qpos: np.ndarray,
    qvel: np.ndarray,
    qacc: np.ndarray,
    sites: tuple[str, ...],
) -> tuple[np.ndarray, np.ndarray]:
    """Controls and contact forces producing qacc at (qpos, qvel) with the sites on the floor:
    (ctrl (nu,), force (nsites, 3) N, world axes, the floor's force on each site).

    Solves M qacc + qfrc_bias - qfrc_passive = qfrc_actuator(ctrl) + sum_i J_i^T f_i (MuJoCo's
    continuous-time inverse dynamics with constraints off; J_i from `mj_jacSite`,
    translational): the rows the actuators cannot reach fix the forces (least squares, minimum
    norm: no internal squeeze between the sites), the rest the controls (least squares).
    Controls are not clipped to their range, forces not checked against friction.
    """
    mc = copy.copy(m)
    mc.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)  # forces are the unknowns
    mc.opt.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_INVDISCRETE)
    d = mujoco.MjData(mc)
    d.qpos[:], d.qvel[:] = qpos, qvel
    mujoco.mj_forward(mc, d)
    d.qacc[:] = qacc
    mujoco.mj_inverse(mc, d)
    need = d.qfrc_inverse.copy()
    base, act = actuator_matrix(mc, d)
    jac = np.empty((3 * len(sites), m.nv))
    for i, s in enumerate(site_ids(m, sites)):
        mujoco.mj_jacSite(mc, d, jac[3 * i : 3 * i + 3], None, s)
    rhs = need - base
    unreached = np.eye(m.nv) - act @ np.linalg.pinv(act)
    force = np.linalg.lstsq(unreached @ jac.T, unreached @ rhs, rcond=None)[0]
    ctrl = np.linalg.lstsq(act, rhs - jac.T @ force, rcond=None)[0]
    return ctrl, force.reshape(len(sites), 3)


def stance_statics(
    m: mujoco.MjModel, qpos: np.ndarray, sites: tuple[str, ...]
) -> tuple[np.ndarray, np.ndarray]:
    """Controls and contact forces holding qpos at rest: `stance_inverse` at qvel = qacc = 0."""
    zero = np.zeros(m.nv)
    return stance_inverse(m, qpos, zero, zero, sites)


@dataclass(frozen=True, eq=False)
class RestingOffset:
    """Where MuJoCo's soft contact carries a pose at rest.

    Attributes:
        offset_m: how far the floating base is lowered (world z, m; > 0 is into the floor).
        residual: (nv,) generalised force still unbalanced there at rest with the given
            controls, qfrc_inverse - qfrc_actuator (N or N.m): 0 on every row is an exact
            equilibrium.
        site_force: (nsites, 3) MuJoCo's contact force on each site there (N, world axes).
    """

    offset_m: float
    residual: np.ndarray
    site_force: np.ndarray

    def to_dict(self) -> dict:
        """JSON-ready offset (m), largest residual (N or N.m) and site forces (N, world)."""
        return {
            "resting_offset_m": self.offset_m,
            "max_residual": float(np.abs(self.residual).max(initial=0.0)),
            "site_force_n": self.site_force.tolist(),
        }


def lowered(m: mujoco.MjModel, qpos: np.ndarray, offset: float) -> np.ndarray:
    """qpos (..., nq) with the floating base lowered by offset (m, world z)."""
    out = np.array(qpos, float, copy=True)
    out[..., vertical_base_dof(m)[0]] -= offset
    return out


def resting_offset(
    m: mujoco.MjModel,
    qpos: np.ndarray,
    ctrl: np.ndarray,
    sites: tuple[str, ...],
    *,
    max_offset: float = 0.05,
) -> RestingOffset:
    """The downward offset of the floating base at which MuJoCo's contact carries qpos at rest.

    MuJoCo's inverse dynamics with contacts on (`mj_inverse`, qvel = qacc = 0) gives the
    generalised force a rest at the lowered pose needs, contact forces included; the offset is
    the root (Brent, to 1e-12 m) where its vertical base row equals the actuators' (zero for
    joint motors): the soft contact then carries the weight. m: a contact model, invdiscrete
    off; qpos (nq,), ctrl (nu,); max_offset: the search's bound, m.
    """
    if m.opt.enableflags & int(mujoco.mjtEnableBit.mjENBL_INVDISCRETE):
        raise ValueError("invdiscrete makes mj_inverse a discrete-time inverse: clear it")
    qadr, dof = vertical_base_dof(m)
    d = mujoco.MjData(m)
    d.ctrl[:] = ctrl

    def unbalanced(offset: float) -> np.ndarray:
        d.qpos[:] = qpos
        d.qpos[qadr] -= offset
        d.qvel[:] = 0.0
        d.qacc[:] = 0.0
        mujoco.mj_inverse(m, d)
        mujoco.mj_fwdActuation(m, d)  # mj_inverse leaves qfrc_actuator stale
        return d.qfrc_inverse - d.qfrc_actuator

    if unbalanced(max_offset)[dof] > 0:
        raise ValueError(f"the contact does not carry the pose even {max_offset} m into the floor")
    lo = -max_offset
    if unbalanced(lo)[dof] < 0:
        raise ValueError(f"the pose is carried even {max_offset} m above where it is given")
    found = root_scalar(
        lambda z: unbalanced(z)[dof], bracket=(lo, max_offset), method="brentq", xtol=1e-12
    )
    offset = float(found.root)
    residual = unbalanced(offset)
    force = SiteContacts(m, sites).measure(d).force
    return RestingOffset(offset, residual, force)
