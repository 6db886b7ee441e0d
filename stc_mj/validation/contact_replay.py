"""Replay of a contact plan with MuJoCo's contacts on, stabilised by a time-varying LQR.

The plan (q, v, ctrl and a force per contact site at every physics step: `ContactReference`)
is solved without MuJoCo's contacts; the judge replays it on the contact model
(`contact_model.contact_model`), where the floor pushes back through MuJoCo's soft contact. A
stance on a crouched leg is unstable (the hopper's grows as e^(3.1 t)), so an open-loop replay
tells about the instability, not the plan. `track_contact` adds the correction a robot would:

1. MuJoCo's linearisation of one physics step with the plan's contacts, x+ = A_k x + B_k u + c_k
   (`mjd_transitionFD`, centred differences, on an Euler copy because it refuses RK4; control
   clamping off so that B is not 0 at a bound), at the reference's state and control at every
   physics step; c_k, the affine term, is the model's own step from the reference state minus
   the next reference state (the plan is not exactly a MuJoCo trajectory). The model follows
   the plan's contact schedule (`scheduled`): contacts on in its stances and, without a break,
   in the soft contact's own release and touchdown next to them (the reference is lowered into
   the floor, so its feet touch a little after a planned take-off and before a landing);
   contacts off in the rest of a flight. There a site may brush the floor between the plan's
   points (the builder Luxo's heel: within 25 um for 25 ms after its take-off, below the
   floor between points and under the lowering), and a linearisation with contacts on sees
   floor forces the plan does not have and feeds forward against them: up to 6 x the springs'
   span, growing as the step halves; the Luxo's replays at 0.625 / 0.31 / 0.16 / 0.08 ms parted
   by 0.18 / 0.15 / 0.92 deg, and a joint turned 1.04 deg off the plan; scheduled, 0.034 deg
   between the first two and 0.58 deg off (joint angles). Across a planned impact c_k's
   velocity part is 0: the floor delivers the impulse (MuJoCo's soft contact, over its time
   constant), not the controls;
2. the affine Riccati recursion backwards for gains K_k and feedforward k_k, with weights from
   tolerances: a position error of position_tol_m (slides, a free joint's position) or
   angle_tol_deg (hinges, rotations) costs as much as a correction of correction_share of the
   control's span; a velocity error of tolerance / velocity_time_s as much as that position;
   in a planned flight that ends on several sites at once, also the landing attitude: the
   heights of those sites relative to each other (`attitude_costs`), an error of
   attitude_tol_m costing as much as a tolerance-sized position error. In flight the centre
   of mass is ballistic and nothing corrects it, but the feet's attitude can be: a plan sets
   its feet down with zero velocity, so a site a few mm high lands tens of ms late (the
   hopper's hop, measured: heel 3.6 mm high and toe 0.9 mm at the planned touchdown, the heel
   29 ms late, one mesh step being 25 ms; with the attitude weighted at 0.3 mm, 22.7 ms, and
   the floor force within 6.9% of the weight instead of 11.6%);
3. the closed loop u_k = ctrl_k - K_k (x_k - x_ref,k) - k_k, clipped to the control bounds.

State x = (qpos tangent, qvel) in MuJoCo's order (m, rad, m/s, rad/s). At every physics step
the contacts are measured before the step (`contact_sites.SiteContacts`).
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass

import mujoco
import numpy as np

from .contact_sites import SiteContacts, position_angle_dofs, site_ids
from .replay import collected_warnings
from .step_impulse import step_impulse

CORRECTION_SHARE = 0.1  # a tolerance-sized error is worth a correction of 10% of the span
VELOCITY_TIME_S = 0.05  # a velocity of tolerance / 0.05 s costs as much as the tolerance
FD_EPS = 1e-6  # mjd_transitionFD's step: ~1e-7 relative accuracy (MUJOCO-CASADI-NOTES)
SUPPORT_SHARE = 0.01  # a planned normal force above 1% of m g is a site pushing on the floor
_STEP_RTOL = 1e-9  # the reference's step equals the model's timestep to this share


def _frozen(a, shape: tuple[int, ...], name: str) -> np.ndarray:
    out = np.array(a, float, copy=True)
    if out.shape != shape:
        raise ValueError(f"ContactReference.{name} has shape {out.shape}, expected {shape}")
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class ContactReference:
    """A contact plan sampled at the replay's physics steps.

    Attributes:
        t: (n + 1,) physics-step boundaries, s, evenly spaced by the contact model's timestep.
        qpos: (n + 1, nq) planned positions (MuJoCo qpos order; m, rad).
        qvel: (n + 1, nv) planned velocities (m/s, rad/s).
        ctrl: (n, nu) planned control held over each physics step.
        contact_force: (n + 1, nsites, 3) the floor's force on each site, N, world axes; 0 in
            flight. In stance the sites must be a little into the floor (the plan lowered by
            `contact_model.resting_offset`): MuJoCo's contact at a distance of exactly 0 is
            not active, and a tracker linearised there sees flight (the hopper's crouch then
            falls over with the tracker, 90 deg in 1.5 s; see unsupported_steps).
        sites: the contact sites' MuJoCo names, in contact_force's order.
        ctrl_lower, ctrl_upper: (nu,) control bounds (corrections are clipped to them).
        impact_steps: the physics steps k (0 <= k < n) across which the plan lands with an
            impact: qvel[k] is before it, qvel[k + 1] after (the floor's impulse between).
    """

    t: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    contact_force: np.ndarray
    sites: tuple[str, ...]
    ctrl_lower: np.ndarray
    ctrl_upper: np.ndarray
    impact_steps: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        t = np.asarray(self.t, float)
        if t.ndim != 1 or t.size < 2:
            raise ValueError(f"ContactReference.t needs >= 2 times (got shape {t.shape})")
        n, nq = t.size - 1, np.shape(self.qpos)[-1]
        nv, nu = np.shape(self.qvel)[-1], np.shape(self.ctrl)[-1]
        ns = len(self.sites)
        for name, shape in [
            ("t", (n + 1,)),
            ("qpos", (n + 1, nq)),
            ("qvel", (n + 1, nv)),
            ("ctrl", (n, nu)),
            ("contact_force", (n + 1, ns, 3)),
            ("ctrl_lower", (nu,)),
            ("ctrl_upper", (nu,)),
        ]:
            object.__setattr__(self, name, _frozen(getattr(self, name), shape, name))
        dt = np.diff(self.t)
        if not np.allclose(dt, dt[0], rtol=_STEP_RTOL, atol=0) or dt[0] <= 0:
            raise ValueError(
                f"ContactReference.t must be evenly spaced and increasing (steps "
                f"{dt.min():.9g} .. {dt.max():.9g} s)"
            )
        steps = tuple(int(k) for k in self.impact_steps)
        if any(not 0 <= k < n for k in steps):
            raise ValueError(f"ContactReference.impact_steps {steps} must be in 0 .. {n - 1}")
        object.__setattr__(self, "impact_steps", steps)
        if not np.all(self.ctrl_lower <= self.ctrl_upper):
            raise ValueError(
                f"ctrl_lower {self.ctrl_lower} must be <= ctrl_upper {self.ctrl_upper}"
            )

    @property
    def timestep(self) -> float:
        """The physics step, s."""
        return float(self.t[1] - self.t[0])


@dataclass(frozen=True, eq=False)
class ContactTracking:
    """A contact replay's record (every array per state, n + 1 rows, unless said otherwise).

    Attributes:
        feedback: whether the TV-LQR corrected the controls (False: open loop).
        t: (n + 1,) s. qpos: (n + 1, nq). qvel: (n + 1, nv).
        ctrl: (n, nu) the controls applied (clipped).
        deviation: (n + 1, nv) replay minus reference in the qpos tangent (m, rad).
        max_deviation: (nv,) largest |deviation| per dof over the replay (m for positions,
            deg for angles).
        site_force: (n + 1, nsites, 3) MuJoCo's floor force on each site, N, world axes.
        site_impulse: (n, nsites, 3) the floor's impulse on each site over each physics step
            as the integrator applied it, N.s, world axes (`step_impulse`: with RK4 not the
            step's first force x timestep, which misses most of an impact's rise); None when
            the replay was run with impulses=False.
        penetration: (n + 1, nsites) m. in_contact: (n + 1, nsites) bool.
        site_pos: (n + 1, nsites, 3) m, world. unplanned_n: (n + 1,) floor force on bodies
            without sites, N.
        max_correction: (nu,) largest |applied - planned control| as a share of its span.
        saturated_fraction: share of the steps where clipping changed some control.
        diverged: the simulation went non-finite or MuJoCo warned; divergence says how.
        warnings: MuJoCo's warnings.
        unsupported_steps: reference states where the plan has a site pushing on the floor
            (normal force > SUPPORT_SHARE of m g) but MuJoCo's contact is not active there: a
            stance at exactly the floor's height (MuJoCo's contact needs a little penetration;
            see `contact_model.resting_offset`), which the linearisation then sees as flight.
        seconds: wall time of (linearisation, Riccati and the support check; simulation), s.
    """

    feedback: bool
    t: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    deviation: np.ndarray
    max_deviation: np.ndarray
    site_force: np.ndarray
    site_impulse: np.ndarray | None
    penetration: np.ndarray
    in_contact: np.ndarray
    site_pos: np.ndarray
    unplanned_n: np.ndarray
    max_correction: np.ndarray
    saturated_fraction: float
    diverged: bool
    divergence: str
    warnings: tuple[str, ...]
    unsupported_steps: int
    seconds: tuple[float, float]
    is_angle: np.ndarray  # (nv,) bool, which dofs are angles

    @property
    def max_position_m(self) -> float:
        """Largest |deviation| of a position dof, m (inf when diverged). Per dof, as the
        tracker weighs errors; the verdict measures in the model's coordinates
        (`contact_judge.coordinate_deviation`: the lamp's base point, absolute angles)."""
        return float(self.max_deviation[~self.is_angle].max(initial=0.0))

    @property
    def max_angle_deg(self) -> float:
        """Largest |deviation| of an angle dof (a joint angle), deg (inf when diverged)."""
        return float(self.max_deviation[self.is_angle].max(initial=0.0))

    def to_dict(self) -> dict:
        """JSON-ready summary: deviations per dof (m, deg), corrections (share of span),
        outcome."""
        return {
            "feedback": self.feedback,
            "max_position_dof_deviation_m": self.max_position_m,
            "max_angle_dof_deviation_deg": self.max_angle_deg,
            "max_deviation_per_dof": self.max_deviation.tolist(),
            "max_correction_of_span": self.max_correction.tolist(),
            "saturated_fraction": self.saturated_fraction,
            "diverged": self.diverged,
            "divergence": self.divergence,
            "unsupported_steps": self.unsupported_steps,
            "seconds_linearise": self.seconds[0],
            "seconds_simulate": self.seconds[1],
        }


def _tangent(m: mujoco.MjModel, q_ref: np.ndarray, q: np.ndarray, out: np.ndarray) -> None:
    mujoco.mj_differentiatePos(m, out, 1.0, q_ref, q)


def _gains(
    m: mujoco.MjModel,
    ref: ContactReference,
    q_w: np.ndarray,
    r_w: np.ndarray,
    extra: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(K (n, nu, 2nv), feedforward (n, nu)) of the affine TV-LQR about the reference with
    state cost q_w (+ extra[k] at state k, (n + 1, 2nv, 2nv), when given).

    The tracker's model follows the plan's contact schedule (`scheduled`): a step of a planned
    stance is linearised, and its affine term taken, with MuJoCo's contacts on; a step of a
    planned flight with them off. Across a planned impact the affine
    term's velocity part is 0 (`ContactReference.impact_steps`): the floor, not the controls,
    delivers the planned impulse."""
    lin = copy.copy(m)
    if lin.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
        lin.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    lin.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL)
    lin_free, m_free = _contacts_off(lin), _contacts_off(m)
    with_contact = scheduled(m, ref)
    models = {True: (lin, m), False: (lin_free, m_free)}
    data = {key: (mujoco.MjData(a), mujoco.MjData(b)) for key, (a, b) in models.items()}
    n, nv, nu = len(ref.ctrl), m.nv, m.nu
    a_mats = np.zeros((n, 2 * nv, 2 * nv))
    b_mats = np.zeros((n, 2 * nv, nu))
    drift = np.zeros((n, 2 * nv))
    for k in range(n):
        key = bool(with_contact[k])
        (ml, ms), (d_lin, d) = models[key], data[key]
        d_lin.qpos[:], d_lin.qvel[:], d_lin.ctrl[:] = ref.qpos[k], ref.qvel[k], ref.ctrl[k]
        mujoco.mjd_transitionFD(ml, d_lin, FD_EPS, True, a_mats[k], b_mats[k], None, None)
        d.qpos[:], d.qvel[:], d.ctrl[:] = ref.qpos[k], ref.qvel[k], ref.ctrl[k]
        mujoco.mj_step(ms, d)
        _tangent(m, ref.qpos[k + 1], d.qpos, drift[k, :nv])
        drift[k, nv:] = d.qvel - ref.qvel[k + 1]
    drift[list(ref.impact_steps), nv:] = 0.0
    gains = np.zeros((n, nu, 2 * nv))
    ff = np.zeros((n, nu))
    p, s = q_w.copy(), np.zeros(2 * nv)
    if extra is not None:
        p = p + extra[n]
    for k in range(n - 1, -1, -1):
        a, b = a_mats[k], b_mats[k]
        q_k = q_w if extra is None else q_w + extra[k]
        bp = b.T @ p
        lhs = r_w + bp @ b
        gains[k] = np.linalg.solve(lhs, bp @ a)
        pc = p @ drift[k] + s
        ff[k] = np.linalg.solve(lhs, b.T @ pc)
        closed = a - b @ gains[k]
        s = closed.T @ pc
        p = q_k + a.T @ p @ closed
        p = 0.5 * (p + p.T)
    return gains, ff


def scheduled(m: mujoco.MjModel, ref: ContactReference) -> np.ndarray:
    """(n,) bool: the physics steps the tracker models with MuJoCo's contacts on. Those that
    start at a state where the plan has a site pushing on the floor (normal force > 0), and
    around them, while the reference stays touching the floor without a break, the soft
    contact's own take-off and touchdown (the reference is lowered into the floor for its
    stances, so its feet touch a little after a planned take-off and before a landing). A
    touch in the middle of a planned flight, cut off from the stances by states clear of the
    floor, is the plan's interpolation brushing the floor between its points: contacts off."""
    on = np.any(np.asarray(ref.contact_force)[:-1, :, 2] > 0, axis=1)
    d = mujoco.MjData(m)
    touching = np.zeros(len(on), bool)
    for k in np.flatnonzero(~on):
        d.qpos[:] = ref.qpos[k]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        touching[k] = d.ncon > 0
    out = on.copy()
    for order in (range(len(on)), range(len(on) - 1, -1, -1)):
        previous = False
        for k in order:
            if on[k]:
                previous = True
            elif previous and touching[k]:
                out[k] = True
            else:
                previous = False
    return out


def _contacts_off(m: mujoco.MjModel) -> mujoco.MjModel:
    """A copy of m with MuJoCo's contacts disabled (the tracker's model of a planned flight)."""
    free = copy.copy(m)
    free.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    return free


def attitude_costs(
    m: mujoco.MjModel, ref: ContactReference, tol_m: float, velocity_time_s: float
) -> np.ndarray | None:
    """(n + 1, 2nv, 2nv) the landing attitude's cost at every state of a planned flight (no site
    with a planned floor force) that ends on two sites or more: for every pair (i, j) of the
    sites the next stance starts on, the row r = J_i,z - J_j,z (their height difference per
    unit of state), weighted 1 / tol_m^2 on positions and (velocity_time_s / tol_m)^2 on
    velocities: an error of tol_m costs as much as a position tolerance (the q_w of
    track_contact). None when no flight ends on two sites."""
    on: np.ndarray = np.asarray(ref.contact_force)[..., 2] > 0  # (n + 1, nsites)
    flight = np.logical_not(np.any(on, axis=1))
    ids = site_ids(m, ref.sites)
    nv, n1 = m.nv, len(ref.t)
    out = np.zeros((n1, 2 * nv, 2 * nv))
    landing: np.ndarray | None = None  # the sites the next stance starts on
    d = mujoco.MjData(m)
    jac = np.zeros((len(ids), 3, nv))
    used = False
    for k in range(n1 - 1, -1, -1):  # backwards: a flight state knows its touchdown
        if not flight[k]:
            landing = on[k]
            continue
        if landing is None or landing.sum() < 2:
            continue
        d.qpos[:] = ref.qpos[k]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        for i, s in enumerate(ids):
            mujoco.mj_jacSite(m, d, jac[i], None, int(s))
        sel = np.flatnonzero(landing)
        rows = np.array([jac[i, 2] - jac[j, 2] for a, i in enumerate(sel) for j in sel[a + 1 :]])
        w = 1.0 / tol_m**2
        out[k, :nv, :nv] = w * rows.T @ rows
        out[k, nv:, nv:] = w * velocity_time_s**2 * rows.T @ rows
        used = True
    return out if used else None


def _unsupported(m: mujoco.MjModel, ref: ContactReference, meter: SiteContacts) -> int:
    """Reference states with a planned push on the floor where MuJoCo has no contact."""
    weight = mujoco.mj_getTotalmass(m) * np.linalg.norm(m.opt.gravity)
    pushing = ref.contact_force[..., 2] > SUPPORT_SHARE * weight  # (n + 1, nsites)
    d = mujoco.MjData(m)
    count = 0
    for k in np.flatnonzero(pushing.any(axis=1)):
        d.qpos[:], d.qvel[:] = ref.qpos[k], ref.qvel[k]
        d.ctrl[:] = ref.ctrl[min(k, len(ref.ctrl) - 1)]
        mujoco.mj_forward(m, d)
        count += bool(np.any(pushing[k] & ~meter.measure(d).in_contact))
    return count


def track_contact(
    m: mujoco.MjModel,
    ref: ContactReference,
    *,
    feedback: bool = True,
    position_tol_m: float = 0.01,
    angle_tol_deg: float = 1.0,
    correction_share: float = CORRECTION_SHARE,
    velocity_time_s: float = VELOCITY_TIME_S,
    affine: bool = True,
    qpos0: np.ndarray | None = None,
    qvel0: np.ndarray | None = None,
    attitude_tol_m: float | None = None,
    impulses: bool = True,
) -> ContactTracking:
    """Replay ref on the contact model m, with the TV-LQR tracker or open loop.

    Args:
        m: the contact model (`contact_model`), whose timestep is the reference's.
        ref: the plan at the physics steps.
        feedback: False for the open-loop replay of ref.ctrl.
        position_tol_m: the position error (m) worth correction_share of a control's span.
        angle_tol_deg: the angle error (deg) worth as much.
        correction_share: that share of each control's span (ctrl_upper - ctrl_lower).
        velocity_time_s: a velocity error of tolerance / velocity_time_s is worth as much.
        affine: False drops the feedforward of the affine term (pure TV-LQR, for comparison).
        qpos0: the initial positions (nq,), if not the reference's first (a disturbance).
        qvel0: the initial velocities (nv,), likewise.
        attitude_tol_m: the landing attitude's tolerance in flight, m (None: not weighted;
            see the module docstring).
        impulses: record site_impulse (with RK4, three more forward passes per step: on the
            hopper's hop 3.4 s of a 1.6 s replay); False leaves it None.
    """
    if abs(ref.timestep - m.opt.timestep) > _STEP_RTOL * m.opt.timestep:
        raise ValueError(
            f"the reference's step {ref.timestep:.9g} s is not the contact model's timestep "
            f"{m.opt.timestep:.9g} s"
        )
    nv, nu, n = m.nv, m.nu, len(ref.ctrl)
    angle = position_angle_dofs(m)
    lo, hi = ref.ctrl_lower, ref.ctrl_upper
    own = np.ptp(ref.ctrl, axis=0)
    span = np.where(np.isfinite(hi - lo), hi - lo, np.maximum(own, 1.0))
    start = time.perf_counter()
    with collected_warnings() as messages:
        if feedback:
            tol = np.where(angle, math.radians(angle_tol_deg), position_tol_m)
            q_w = np.diag(np.concatenate([1 / tol**2, (velocity_time_s / tol) ** 2]))
            r_w = np.diag(1.0 / (correction_share * span) ** 2)
            extra = None
            if attitude_tol_m is not None:
                extra = attitude_costs(m, ref, attitude_tol_m, velocity_time_s)
            gains, ff = _gains(m, ref, q_w, r_w, extra)
            if not affine:
                ff[:] = 0.0
        else:
            gains, ff = np.zeros((n, nu, 2 * nv)), np.zeros((n, nu))
        meter = SiteContacts(m, ref.sites)
        unsupported = _unsupported(m, ref, meter)
        linearised = time.perf_counter()
        roll = _roll_out(m, ref, meter, gains, ff, qpos0, qvel0, messages, impulses)
    done = time.perf_counter()
    qpos, applied, why = roll.qpos, roll.ctrl, roll.why
    dev = np.full((n + 1, nv), np.nan)
    for k in range(n + 1):
        if np.isfinite(qpos[k]).all():
            _tangent(m, ref.qpos[k], qpos[k], dev[k])
    finite = bool(np.isfinite(dev).all()) and not why
    shown = np.where(angle, np.degrees(np.abs(dev)), np.abs(dev))
    max_dev = shown.max(axis=0) if finite else np.full(nv, math.inf)
    correction = np.abs(applied - ref.ctrl).max(axis=0) / span
    return ContactTracking(
        feedback=feedback,
        t=np.array(ref.t),
        qpos=qpos,
        qvel=roll.qvel,
        ctrl=applied,
        deviation=dev,
        max_deviation=max_dev,
        site_force=roll.force,
        site_impulse=roll.impulse,
        penetration=roll.depth,
        in_contact=roll.touching,
        site_pos=roll.pos,
        unplanned_n=roll.unplanned,
        max_correction=correction,
        saturated_fraction=roll.saturated / max(n, 1),
        diverged=not finite,
        divergence=why,
        warnings=tuple(messages),
        unsupported_steps=unsupported,
        seconds=(linearised - start, done - linearised),
        is_angle=angle,
    )


@dataclass
class _Roll:
    """What one closed-loop (or open-loop) roll-out of the contact model recorded, per step."""

    qpos: np.ndarray  # (n + 1, nq)
    qvel: np.ndarray  # (n + 1, nv)
    ctrl: np.ndarray  # (n, nu) the controls applied, after clipping
    force: np.ndarray  # (n + 1, nsite, 3) N, world axes
    impulse: np.ndarray | None  # (n, nsite, 3) N.s, world axes, per step (None: not asked)
    pos: np.ndarray  # (n + 1, nsite, 3) m
    depth: np.ndarray  # (n + 1, nsite) m
    touching: np.ndarray  # (n + 1, nsite) bool
    unplanned: np.ndarray  # (n + 1,) N
    saturated: int  # steps with a clipped control
    why: str  # why the roll-out stopped early ("" if it ran to the end)


def _roll_out(m, ref, meter, gains, ff, qpos0, qvel0, messages, impulses) -> _Roll:
    """Step m from ref's first state (or qpos0, qvel0) with u = ctrl - K err - ff, clipped to
    the control bounds; measure the sites' contacts at every step; stop at a non-finite control
    or at MuJoCo's warning or reset (collected in messages); with impulses, each step's site
    impulses as the integrator applied them."""
    nq, nv, n, ns = m.nq, m.nv, len(ref.ctrl), len(ref.sites)
    lo, hi = ref.ctrl_lower, ref.ctrl_upper
    d, scratch = mujoco.MjData(m), mujoco.MjData(m)
    d.qpos[:] = ref.qpos[0] if qpos0 is None else qpos0
    d.qvel[:] = ref.qvel[0] if qvel0 is None else qvel0
    qpos, qvel = np.full((n + 1, nq), np.nan), np.full((n + 1, nv), np.nan)
    force, pos = np.full((n + 1, ns, 3), np.nan), np.full((n + 1, ns, 3), np.nan)
    impulse = np.full((n, ns, 3), np.nan) if impulses else None
    depth, unplanned = np.full((n + 1, ns), np.nan), np.full(n + 1, np.nan)
    touching = np.zeros((n + 1, ns), bool)
    applied = np.array(ref.ctrl, float, copy=True)
    err = np.zeros(2 * nv)
    saturated, why = 0, ""
    with np.errstate(all="ignore"):
        for k in range(n + 1):
            qpos[k], qvel[k] = d.qpos, d.qvel
            _tangent(m, ref.qpos[k], d.qpos, err[:nv])
            err[nv:] = d.qvel - ref.qvel[k]
            j = min(k, n - 1)  # the last state is measured with the last control
            u = ref.ctrl[j] - gains[j] @ err - ff[j]
            if not np.all(np.isfinite(u)):
                why = f"non-finite state at t = {ref.t[k]:.6g} s"
                break
            clipped = np.clip(u, lo, hi)
            d.ctrl[:] = clipped
            mujoco.mj_forward(m, d)
            got = meter.measure(d)
            force[k], depth[k], touching[k] = got.force, got.penetration, got.in_contact
            pos[k], unplanned[k] = got.pos, got.unplanned_n
            if k == n:
                break
            saturated += bool(np.any(np.abs(clipped - u) > 1e-12))
            applied[k] = clipped
            if impulse is not None:
                impulse[k] = step_impulse(m, d, meter, got.force, scratch)
            before = d.time
            mujoco.mj_step(m, d)
            if messages or abs(d.time - before - m.opt.timestep) > 1e-9:
                why = f"MuJoCo reset or warned at t = {ref.t[k]:.6g} s: {messages[:1]}"
                break
    return _Roll(
        qpos, qvel, applied, force, impulse, pos, depth, touching, unplanned, saturated, why
    )
