"""Contact replay: the hopper standing in a crouch with MuJoCo's contacts on, the resting
penetration, per-site forces against MuJoCo's constraint force, and take-off / landing times
against free fall."""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from scipy.interpolate import CubicHermiteSpline

from stc_mj.model import load_model
from stc_mj.validation.contact_model import (
    FLOOR_NAME,
    contact_model,
    lowered,
    resting_offset,
    stance_inverse,
    stance_statics,
)
from stc_mj.validation.contact_replay import ContactReference, track_contact
from stc_mj.validation.contact_sites import CLEARANCE_M, SiteContacts, contact_report
from stc_mj.validation.step_impulse import rk4_stages

HOPPER = Path(__file__).resolve().parents[1] / "examples" / "models" / "hopper.xml"
SITES = ("heel", "toe")
H = 0.025  # s, the hop plan's mesh step (1.5 s / 60 partitions)
# Heel and toe exactly on z = 0, the centre of mass above the middle of the foot.
CROUCH = np.array([0.0, -0.11315809, -0.53139819, -0.3, -0.6, 0.36860181])
ROOT, ANGLES = [0, 1], [2, 3, 4, 5]  # rootx, rootz (m); rooty and the three joints (rad)
STAND_S = 1.5


@functools.cache
def hopper() -> tuple[mujoco.MjModel, dict]:
    return contact_model(load_model(HOPPER), H, SITES, 0.0)


@functools.cache
def standing() -> tuple[ContactReference, float]:
    """The crouch held for STAND_S on the contact model: static controls and forces, the base
    lowered by the resting offset."""
    m, _ = hopper()
    ctrl, force = stance_statics(m, CROUCH, SITES)
    offset = resting_offset(m, CROUCH, ctrl, SITES).offset_m
    q = lowered(m, CROUCH, offset)
    n = round(STAND_S / m.opt.timestep)
    ref = ContactReference(
        t=np.arange(n + 1) * m.opt.timestep,
        qpos=np.tile(q, (n + 1, 1)),
        qvel=np.zeros((n + 1, m.nv)),
        ctrl=np.tile(ctrl, (n, 1)),
        contact_force=np.tile(force, (n + 1, 1, 1)),
        sites=SITES,
        ctrl_lower=m.actuator_ctrlrange[:, 0],
        ctrl_upper=m.actuator_ctrlrange[:, 1],
    )
    return ref, offset


# A push: the thigh turning at 0.05 rad/s at t = 0. The crouch is an exact equilibrium of the
# contact model (see test_resting_offset_is_an_equilibrium), so without a disturbance even the
# open loop would stay put for 1.5 s; its fastest unstable mode grows as e^(3.1 t), about 100x
# over the stand.
PUSH = np.array([0.0, 0.0, 0.0, 0.05, 0.0, 0.0])


@functools.cache
def pushed(feedback: bool):
    m, _ = hopper()
    ref, _ = standing()
    return track_contact(m, ref, feedback=feedback, qvel0=PUSH)


def test_standing_crouch_is_held_by_the_tracker_and_not_open_loop():
    tracked, open_loop = pushed(True), pushed(False)
    assert not tracked.diverged and not open_loop.diverged
    dev = tracked.max_deviation  # m for the root slides, deg for the angles
    # The thresholds the contact verdict will use: 1 cm for the base, 1 deg for angles.
    assert np.all(dev[ROOT] <= 0.01), f"root off by {dev[ROOT]} m"
    assert np.all(dev[ANGLES] <= 1.0), f"angles off by {dev[ANGLES]} deg"
    # The tracker stays well inside its authority: no step at a control bound.
    assert tracked.saturated_fraction == 0.0
    assert np.all(tracked.max_correction < 0.5), tracked.max_correction
    # Open loop the same push is amplified: at least 5x the angle tolerance and 3 cm at the root.
    assert open_loop.max_angle_deg > 5.0, open_loop.max_deviation
    assert open_loop.max_position_m > 0.03, open_loop.max_deviation
    # Both stand on the foot throughout (no take-off, no other body on the floor).
    for run in (tracked, open_loop):
        assert run.in_contact.all()
        assert np.nanmax(run.unplanned_n) == 0.0
        assert run.unsupported_steps == 0
        assert json.loads(json.dumps(run.to_dict()))["diverged"] is False


def test_a_stance_exactly_on_the_floor_is_flagged():
    # Not lowered by the resting offset, the crouch's sites are at a distance of exactly 0, where
    # MuJoCo's contact is not active: every state of the stance is unsupported.
    m, _ = hopper()
    ref, _ = standing()
    short = 40  # physics steps: the flag is set before the simulation, which may be short
    on_floor = dataclasses.replace(
        ref,
        t=ref.t[: short + 1],
        qpos=np.tile(CROUCH, (short + 1, 1)),
        qvel=ref.qvel[: short + 1],
        ctrl=ref.ctrl[:short],
        contact_force=ref.contact_force[: short + 1],
    )
    assert track_contact(m, on_floor, feedback=False).unsupported_steps == short + 1


def test_resting_offset_is_an_equilibrium():
    m, _ = hopper()
    ref, offset = standing()
    # The soft contact needs a little penetration to carry 155 N: tens of micrometres at a time
    # constant of 5 ms (MuJoCo's default solimp makes it stiff at rest).
    assert 1e-6 < offset < 1e-3, offset
    # Independent witness: MuJoCo's forward dynamics at the lowered pose with the static
    # controls. A residual of 1e-6 N (Brent's root to 1e-12 m times a contact stiffness of
    # ~7e6 N/m) on 15.8 kg gives accelerations of ~1e-7; 1e-5 leaves 100x for the rotational
    # rows (smaller inertias).
    d = mujoco.MjData(m)
    d.qpos[:], d.ctrl[:] = ref.qpos[0], ref.ctrl[0]
    mujoco.mj_forward(m, d)
    assert np.abs(d.qacc).max() < 1e-5, d.qacc
    # MuJoCo's own contact force at rest splits the weight as the static solve does (the crouch
    # has its centre of mass over the middle of the foot); 1e-4 N is 1e-6 of the weight.
    measured = SiteContacts(m, SITES).measure(d).force
    np.testing.assert_allclose(measured, ref.contact_force[0], atol=1e-4)
    # The static controls are what MuJoCo's contact inverse dynamics asks of the actuators.
    d.qacc[:] = 0.0
    mujoco.mj_inverse(m, d)
    mujoco.mj_fwdActuation(m, d)
    np.testing.assert_allclose(d.qfrc_inverse, d.qfrc_actuator, atol=1e-5)


def test_standing_contact_force_matches_the_plan():
    m, _ = hopper()
    ref, _ = standing()
    rep = contact_report(m, ref, pushed(True), interval_s=H)
    # Tolerance 10% of m g, the share the contact verdict will allow: the reference forces are
    # MuJoCo's own at rest (previous test), so what remains is the push's transient; the split
    # between heel and toe is what is sensitive (~7e6 N/m per contact: a 1 um tilt moves 5% of
    # the weight), the net force much less so.
    assert rep.force_rms_of_weight <= 0.10, rep.to_dict()
    assert rep.net_force_rms_of_weight <= 0.10, rep.to_dict()
    assert rep.interval_force_rms_of_weight <= 0.10, rep.to_dict()
    for s in rep.sites:
        assert s.takeoff_s == () and s.landing_s == ()
        assert s.max_penetration_m < 1e-3  # a millimetre: tens of micrometres at rest
        assert s.max_slip_m < 1e-3  # the footprint holds to a millimetre
    assert rep.final_position_error_m < 0.01 and rep.final_angle_error_deg < 1.0
    assert json.loads(json.dumps(rep.to_dict()))["sites"][0]["site"] == "heel"


def test_site_forces_are_the_constraint_force_on_the_base():
    # A sliding stance: the hopper at rest on its foot, moving forward at 0.3 m/s, so friction
    # acts. The base's two slides see exactly the total contact force (world x and z), which
    # checks the contact frame's rotation, the sign and the assignment to sites.
    m, _ = hopper()
    ref, _ = standing()
    d = mujoco.MjData(m)
    d.qpos[:], d.ctrl[:] = ref.qpos[0], ref.ctrl[0]
    d.qvel[0] = 0.3
    mujoco.mj_forward(m, d)
    f = SiteContacts(m, SITES).measure(d).force
    assert abs(f[:, 0].sum()) > 1.0  # friction is acting (N)
    # Joint limits act on the joints, not on the slides: rows 0 and 1 are contacts only.
    np.testing.assert_allclose(f[:, 0].sum(), d.qfrc_constraint[0], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(f[:, 2].sum(), d.qfrc_constraint[1], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(f[:, 1], 0.0, atol=1e-9)  # planar: no force along y


def _squat_pose(m, s: float, guess: np.ndarray) -> np.ndarray:
    """The crouch lowered by 0.15 s m and leaning 0.4 s rad forward (s in 0..1), the heel where
    it was, the foot level, the centre of mass over the middle of the foot (Newton)."""
    d = mujoco.MjData(m)
    heel, toe = (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, n) for n in SITES)

    def place(q):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)

    place(CROUCH)
    heel0, middle = d.site_xpos[heel].copy(), 0.5 * (d.site_xpos[heel, 0] + d.site_xpos[toe, 0])
    q = guess.copy()
    q[1], q[2] = CROUCH[1] - 0.15 * s, CROUCH[2] - 0.4 * s
    free = [0, 3, 4, 5]  # rootx and the three joints
    jh, jc = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for _ in range(30):
        place(q)
        r = [*(d.site_xpos[heel, [0, 2]] - heel0[[0, 2]]), q[2] - q[3:].sum(),
             d.subtree_com[1, 0] - middle]  # fmt: skip
        if np.abs(r).max() < 1e-13:
            return q
        mujoco.mj_jacSite(m, d, jh, None, heel)
        mujoco.mj_jacSubtreeCom(m, d, jc, 1)
        jac = np.array([jh[0], jh[2], [0, 0, 1, -1, -1, -1], jc[0]])[:, free]
        q[free] -= np.linalg.solve(jac, r)
    raise AssertionError(f"squat pose at s = {s} did not converge: {r}")


@functools.cache
def squat() -> ContactReference:
    """A 15 cm squat, down and up in 0.75 s, as a plan gives it: q, v, ctrl and forces at mesh
    nodes h apart (inverse dynamics with the sites on the floor), positions interpolated by
    cubic Hermite from (q, v), controls and forces linearly, sampled at the physics steps."""
    m, _ = hopper()
    duration, eps = 0.75, 1e-4  # s; eps: the central differences' step for v and a
    nodes = np.arange(round(duration / H) + 1) * H
    poses, guess = [], CROUCH.copy()
    for t in nodes:
        for dt in (-eps, 0.0, eps):
            guess = _squat_pose(m, 0.5 * (1 - math.cos(2 * math.pi * (t + dt) / duration)), guess)
            poses.append(guess)
    p = np.array(poses).reshape(len(nodes), 3, m.nq)
    q, v, a = p[:, 1], (p[:, 2] - p[:, 0]) / (2 * eps), (p[:, 2] - 2 * p[:, 1] + p[:, 0]) / eps**2
    solved = [stance_inverse(m, *x, SITES) for x in zip(q, v, a, strict=True)]
    ctrl, force = np.array([c for c, _ in solved]), np.array([f for _, f in solved])
    step = m.opt.timestep
    t = np.arange(round(duration / step) + 1) * step
    path = CubicHermiteSpline(nodes, q, v)
    mid = t[:-1] + step / 2  # a control is held over its step: its value at the middle
    offset = resting_offset(m, q[0], ctrl[0], SITES).offset_m
    return ContactReference(
        t=t,
        qpos=lowered(m, path(t), offset),
        qvel=path(t, 1),
        ctrl=np.stack([np.interp(mid, nodes, c) for c in ctrl.T], axis=1),
        contact_force=np.stack(
            [
                np.stack([np.interp(t, nodes, f) for f in site.T], axis=1)
                for site in force.transpose(1, 0, 2)
            ],
            axis=1,
        ),  # fmt: skip
        sites=SITES,
        ctrl_lower=m.actuator_ctrlrange[:, 0],
        ctrl_upper=m.actuator_ctrlrange[:, 1],
    )


def test_squat_is_tracked_and_chatter_is_not_flight():
    m, _ = hopper()
    ref = squat()
    # The plan stays inside the joints' ranges (a limit would push back in MuJoCo).
    lo, hi = m.jnt_range[3:, 0], m.jnt_range[3:, 1]
    assert np.all((ref.qpos[:, 3:] > lo) & (ref.qpos[:, 3:] < hi))
    run = track_contact(m, ref)
    rep = contact_report(m, ref, run, interval_s=H)
    assert np.all(run.max_deviation[ROOT] <= 0.01), run.max_deviation
    assert np.all(run.max_deviation[ANGLES] <= 1.0), run.max_deviation
    # The stiff soft contact breaks for single steps as the load moves between heel and toe
    # (micrometres, measured: the same share of steps at a quarter of the step and with Euler
    # or implicitfast); the report calls those chatter, not flight.
    breaks = ~run.in_contact
    assert breaks.any(), "the squat no longer chatters: this test lost its point"
    assert np.all(run.site_pos[:, :, 2][breaks] < CLEARANCE_M)
    for s in rep.sites:
        assert s.takeoff_s == () and s.landing_s == (), s
        assert s.chatter_count > 0 and s.max_slip_m < 1e-3
    # Per interval (the momentum the plan's force carries) the force follows the plan to 10%
    # of the weight, as standing does; per physics step the chatter moves whole loads between
    # the sites, so that number is larger (reported, not bounded here).
    assert rep.interval_force_rms_of_weight <= 0.10, rep.to_dict()
    assert rep.force_rms_of_weight > rep.interval_force_rms_of_weight


def _ballistic(m, qpos, qvel, duration) -> ContactReference:
    n = round(duration / m.opt.timestep)
    return ContactReference(
        t=np.arange(n + 1) * m.opt.timestep,
        qpos=np.tile(qpos, (n + 1, 1)),
        qvel=np.tile(qvel, (n + 1, 1)),
        ctrl=np.zeros((n, m.nu)),
        contact_force=np.zeros((n + 1, len(SITES), 3)),
        sites=SITES,
        ctrl_lower=m.actuator_ctrlrange[:, 0],
        ctrl_upper=m.actuator_ctrlrange[:, 1],
    )


def test_landing_of_a_drop_is_detected_within_one_step():
    m, _ = hopper()
    drop = 0.05  # m: heel and toe 5 cm above the floor, at rest
    q = lowered(m, CROUCH, -drop)
    run = track_contact(m, _ballistic(m, q, np.zeros(m.nv), 0.15), feedback=False)
    rep = contact_report(m, _ballistic(m, q, np.zeros(m.nv), 0.15), run)
    # Free fall: RK4 integrates a constant acceleration exactly and the joints do not move
    # (uniform gravity, zero torque), so the sites reach z = 0 at sqrt(2 drop / g); the first
    # state found in contact is the first after that instant.
    fall = math.sqrt(2 * drop / abs(m.opt.gravity[2]))
    for s in rep.sites:
        assert len(s.landing_s) == 1, s
        assert fall < s.landing_s[0] <= fall + m.opt.timestep + 1e-12, (s.landing_s, fall)


def test_takeoff_and_landing_of_a_throw():
    m, _ = hopper()
    ref, _ = standing()
    up = np.zeros(m.nv)
    up[1] = 0.5  # m/s, the whole hopper thrown upwards from its resting crouch
    run = track_contact(m, _ballistic(m, ref.qpos[0], up, 0.15), feedback=False)
    rep = contact_report(m, _ballistic(m, ref.qpos[0], up, 0.15), run)
    dt = m.opt.timestep
    # It leaves the floor in the first step: 0.5 m/s clears tens of micrometres in < dt.
    assert all(s.takeoff_s == (dt,) for s in rep.sites), rep.to_dict()
    # From the first free state the sites fly a parabola; landing = the first state after
    # they return to z = 0 (both sites at the same height: the foot is level).
    z0, vz = run.site_pos[1, 0, 2], run.qvel[1, 1]
    g = abs(m.opt.gravity[2])
    back = dt + (vz + math.sqrt(vz**2 + 2 * g * z0)) / g
    for s in rep.sites:
        assert len(s.landing_s) == 1, s
        assert back < s.landing_s[0] <= back + dt + 1e-12, (s.landing_s, back)


def test_open_loop_is_mujocos_own_rollout():
    # The contact replay measures each state with an extra mj_forward before mj_step; that must
    # not change the simulation: bit for bit the same as mujoco.rollout, through a landing.
    from mujoco import rollout

    m, _ = hopper()
    q = lowered(m, CROUCH, -0.02)
    ref = _ballistic(m, q, np.zeros(m.nv), 0.1)
    ref = dataclasses.replace(ref, ctrl=np.tile(standing()[0].ctrl[0], (len(ref.ctrl), 1)))
    run = track_contact(m, ref, feedback=False)
    assert run.in_contact.any()  # it lands
    d = mujoco.MjData(m)
    d.qpos[:] = q
    spec = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
    state = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state, spec)
    out, _ = rollout.rollout(m, d, state[None], ref.ctrl[None])
    np.testing.assert_array_equal(out[0, :, 1 : 1 + m.nq], run.qpos[1:])


def test_step_impulses_are_what_the_integrator_applied():
    """The hopper dropped 2 cm onto the floor with its motors holding the crouch (it arrives
    at 0.53 m/s). step_impulse rebuilds MuJoCo's RK4 step stage by stage: its end state is
    mj_step's to 1e-12 (measured 2.6e-15: the same arithmetic); and the site impulses it weights
    from the stages, with gravity, give the hopper's change of momentum (its only external
    forces: the root slides carry no damping) to 1e-5 of the impulse over the impact's first
    five steps (measured 2.4e-7: a step's change of momentum is RK4's weighted forces only up
    to its own O(dt^5) error). The same window by the first stage's force x timestep is off by
    more than 5% (measured 12.7%), which is why the judge's impact table and the contact
    report's interval forces use the impulses."""
    m, _ = hopper()
    q = lowered(m, CROUCH, -0.02)
    ref = _ballistic(m, q, np.zeros(m.nv), 0.08)
    ref = dataclasses.replace(ref, ctrl=np.tile(standing()[0].ctrl[0], (len(ref.ctrl), 1)))
    run = track_contact(m, ref, feedback=False)
    meter = SiteContacts(m, SITES)
    d, scratch = mujoco.MjData(m), mujoco.MjData(m)
    worst = 0.0
    for k in range(len(ref.ctrl)):
        d.qpos[:], d.qvel[:], d.ctrl[:] = run.qpos[k], run.qvel[k], run.ctrl[k]
        mujoco.mj_forward(m, d)
        impulse, qpos, qvel = rk4_stages(m, d, meter, meter.measure(d).force, scratch)
        np.testing.assert_allclose(impulse, run.site_impulse[k], rtol=0, atol=1e-9)
        end = max(np.abs(qpos - run.qpos[k + 1]).max(), np.abs(qvel - run.qvel[k + 1]).max())
        worst = max(worst, end)
    assert worst < 1e-12, worst

    def momentum(k: int) -> np.ndarray:
        d.qpos[:], d.qvel[:] = run.qpos[k], run.qvel[k]
        mujoco.mj_forward(m, d)
        mujoco.mj_subtreeVel(m, d)
        return m.body_subtreemass[0] * d.subtree_linvel[0]

    first = int(np.argmax(run.in_contact.any(axis=1)))  # the first state touching the floor
    a, b = first - 1, first + 5  # the step that touches and the next five
    dt, weight = m.opt.timestep, m.body_subtreemass[0] * m.opt.gravity
    balance = momentum(b) - momentum(a) - weight * (b - a) * dt  # N.s, the floor's impulse
    impulse = run.site_impulse[a:b].sum(axis=(0, 1))
    assert balance[2] > 5.0  # 10 N.s: the floor stops 15.8 kg falling at 0.53 m/s
    assert np.abs(impulse - balance).max() <= 1e-5 * balance[2], (impulse, balance)
    sampled = run.site_force[a:b].sum(axis=(0, 1)) * dt
    assert abs(sampled[2] - balance[2]) > 0.05 * balance[2], (sampled, balance)
    # the report's force over an interval is MuJoCo's impulse over it (the plan here has none):
    # the whole drop as one interval, each site's |impulse| / (T m g), to round-off
    n = len(ref.ctrl)
    rep = contact_report(m, ref, run, interval_s=n * dt)
    whole = np.linalg.norm(run.site_impulse.sum(axis=0), axis=1) / (n * dt)
    for i, s in enumerate(rep.sites):
        assert s.interval_force_rms_of_weight * rep.weight_n == pytest.approx(whole[i], rel=1e-9)


def test_the_verdict_measures_in_the_models_coordinates():
    """coordinate_deviation, the contact verdict's measure: for the lamp (a planar chain) the
    base point's distance and the absolute link angles, each the sum of the relative joint
    angles below it (thesis coordinates; exact, the map is linear); for the hopper its slides
    as one distance and its hinges as they are. A diverged row stays infinite."""
    import types

    from stc_mj.validation.contact_judge import coordinate_deviation

    lamp = load_model(Path(__file__).resolve().parents[1] / "models" / "luxo.xml")
    sol = types.SimpleNamespace(model=lamp)
    dev = np.array([[0.003, -0.004, 0.01, -0.02, 0.015], [0.0] * 5])  # x0, y0 (m), q1..q3 rad
    pos, ang = coordinate_deviation(sol, dev)  # type: ignore[arg-type]
    absolute = np.degrees(np.cumsum(dev[0, 2:]))  # links 1..3: 0.57, -0.57, 0.29 deg
    assert pos[0] == pytest.approx(0.005, rel=1e-12) and pos[1] == 0.0
    assert ang[0] == pytest.approx(np.abs(absolute).max(), rel=1e-12) and ang[1] == 0.0
    assert ang[0] < np.degrees(np.abs(dev[0, 2:]).max())  # the joint angle, 1.15 deg, is more
    hop = types.SimpleNamespace(model=load_model(HOPPER))
    pos, ang = coordinate_deviation(hop, np.array([[0.003, -0.004, 0.01, -0.02, 0.0, 0.0]]))  # type: ignore[arg-type]
    assert pos[0] == pytest.approx(0.005, rel=1e-12)
    assert ang[0] == pytest.approx(np.degrees(0.02), rel=1e-12)
    pos, ang = coordinate_deviation(hop, np.full((1, 6), np.inf))  # type: ignore[arg-type]
    assert not np.isfinite(pos[0]) and not np.isfinite(ang[0])


def test_settings_of_the_hopper():
    """The contact's solref as two time constants: the spring's (timeconst x dampratio) 0.4 h,
    the damping's (timeconst) h / 5 unless the plan's drift asks for less; the physics step
    divides h and is at most h / 20, timeconst / 2 and the model's own."""
    m, settings = hopper()
    assert settings["timeconst_s"] == pytest.approx(H / 5)
    assert settings["dampratio"] == pytest.approx(2.0) and not settings["solref_from_model"]
    steps = settings["steps_per_interval"]
    assert settings["timestep_s"] * steps == pytest.approx(H, rel=1e-12)
    assert settings["timestep_s"] <= min(settings["timeconst_s"] / 2, H / 20) * (1 + 1e-12)
    assert settings["timestep_s"] <= 0.002  # the model's own
    assert settings["integrator"] == "RK4"
    assert not settings["floor_added"] and settings["floor_geom"] == "floor"
    assert settings["margin_m"] == 0.0 and settings["gap_m"] == 0.0
    assert m.opt.timestep == settings["timestep_s"]
    np.testing.assert_array_equal(m.geom_margin, 0.0)
    touching = [
        mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in settings["contact_geoms"]
    ]
    assert {"floor", "heel", "toe"} <= set(settings["contact_geoms"])  # the foot's spheres
    assert "foot" not in settings["contact_geoms"]  # its capsule does not collide
    np.testing.assert_allclose(m.geom_solref[touching], np.tile([H / 5, 2.0], (len(touching), 1)))
    # A damping time constant from the plan: taken (the spring stays at 0.4 h), and kept
    # within [h / 100, h / 5].
    for asked, got in ((H / 50, H / 50), (H / 1000, H / 100), (H, H / 5)):
        _, s2 = contact_model(load_model(HOPPER), H, SITES, 0.0, asked)
        assert s2["timeconst_s"] == pytest.approx(got)
        assert s2["timeconst_s"] * s2["dampratio"] == pytest.approx(0.4 * H)
        assert s2["timestep_s"] <= got / 2 * (1 + 1e-12)
    assert not m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    assert json.loads(json.dumps(settings)) == settings
    assert json.loads(json.dumps(resting_offset(m, CROUCH, standing()[0].ctrl[0], SITES).to_dict()))


def _leg_xml(floor: str = "", foot: str = "") -> str:
    return f"""
<mujoco>
  <option timestep="0.004"/>
  <worldbody>
    {floor}
    <body name="leg" pos="0 0 0.3">
      <joint name="z" type="slide" axis="0 0 1"/>
      <geom name="shin" type="capsule" fromto="0 0 0 0 0 -0.2" size="0.03" margin="0.02"/>
      <body name="foot" pos="0 0 -0.2">
        <joint name="ankle" type="hinge" axis="0 1 0"/>
        <geom name="sole" type="sphere" size="0.05" {foot}/>
        <site name="sole" pos="0 0 -0.05"/>
      </body>
    </body>
  </worldbody>
  <actuator><motor joint="ankle" ctrlrange="-1 1"/></actuator>
</mujoco>"""


def test_settings_floor_added_and_own_solref_kept():
    m, settings = contact_model(
        load_model(_leg_xml(foot='solref="0.01 0.8"')), 0.02, ("sole",), 0.1
    )
    assert settings["floor_added"] and settings["floor_geom"] == FLOOR_NAME
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_NAME)
    assert m.geom_pos[g, 2] == 0.1 and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE
    assert settings["solref_from_model"]
    sole = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "sole")
    np.testing.assert_allclose(m.geom_solref[sole], [0.01, 0.8])
    # The added floor yields to the model's geom: the sole's contact carries the sole's solref
    # (the sole, 5 cm in radius at z = 0.1 m, is half into the floor at 0.1 m).
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    [c] = [d.contact[i] for i in range(d.ncon) if sole in d.contact[i].geom]
    np.testing.assert_allclose(c.solref, [0.01, 0.8])
    # The shin's 2 cm margin is gone; the step is at most h / 20 (the model's own 10 ms would
    # allow 5 ms) and divides 20 ms.
    np.testing.assert_array_equal(m.geom_margin, 0.0)
    assert settings["timestep_s"] == pytest.approx(0.001) and settings["steps_per_interval"] == 20
    # The model's own solref is kept whatever damping the plan's drift asks for.
    _, again = contact_model(
        load_model(_leg_xml(foot='solref="0.01 0.8"')), 0.02, ("sole",), 0.1, 0.0005
    )
    assert again["timeconst_s"] == 0.01 and again["dampratio"] == 0.8


def test_settings_refuse_a_floor_elsewhere_and_unknown_sites():
    plane = '<geom name="ground" type="plane" size="1 1 0.1" pos="0 0 0.05"/>'
    with pytest.raises(ValueError, match="z = 0.05 m, the plan's at 0"):
        contact_model(load_model(_leg_xml(floor=plane)), 0.02, ("sole",), 0.0)
    with pytest.raises(ValueError, match="not in the model"):
        contact_model(load_model(_leg_xml()), 0.02, ("heel",), 0.0)


def test_reference_says_what_is_wrong():
    m, _ = hopper()
    ref, _ = standing()
    with pytest.raises(ValueError, match=r"contact_force has shape \(3, 1, 3\), expected"):
        ContactReference(
            ref.t[:3], ref.qpos[:3], ref.qvel[:3], ref.ctrl[:2], np.zeros((3, 1, 3)), SITES,
            ref.ctrl_lower, ref.ctrl_upper,
        )  # fmt: skip
    half = ContactReference(
        ref.t[:3] / 2, ref.qpos[:3], ref.qvel[:3], ref.ctrl[:2], ref.contact_force[:3], SITES,
        ref.ctrl_lower, ref.ctrl_upper,
    )  # fmt: skip
    with pytest.raises(ValueError, match="not the contact model's timestep"):
        track_contact(m, half)


def test_a_diverged_stretch_of_the_replay_is_neither_a_flight_nor_chatter():
    """Contact phases read from a replay whose states turned NaN (MuJoCo diverged): the NaN
    stretch is not counted as a take-off, a landing or a chatter break, and no numpy warning
    leaks (an all-NaN nanmax warned on stderr of `solve` before)."""
    import warnings

    from stc_mj.validation.contact_sites import _phases

    t = np.arange(8) * 0.01
    on = np.array([1, 1, 0, 0, 1, 0, 0, 0], bool)
    height = np.array([0, 0, np.nan, np.nan, 0, 0.02, 0.03, 0.02])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ph = _phases(t, on, height, clearance=0.005)
    assert ph.chatter == 0 and ph.takeoff == (0.05,) and ph.landing == ()
