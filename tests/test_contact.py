"""Contact phases in the planner: the schedule, the NLP's contact terms against MuJoCo and the
symbolic witness, and the hopper standing and hopping, judged by MuJoCo with contacts on."""

from __future__ import annotations

import json
from pathlib import Path

import casadi as ca
import mujoco
import numpy as np
import pytest

import stc_mj
from stc_mj.dynamics.inverse import MujocoResidual
from stc_mj.dynamics.planar import planar_chain
from stc_mj.dynamics.symbolic import symbolic_model
from stc_mj.nlp.build import build_nlp
from stc_mj.nlp.contact import planar_qfrc_contact, qfrc_contact
from stc_mj.options import SolveOptions
from stc_mj.phases import Contact, Phase, fitting_partitions, point_schedule
from stc_mj.problem import Keyframe, Problem
from stc_mj.transcription import get_transcription

ROOT = Path(__file__).resolve().parent.parent
HOPPER = ROOT / "examples" / "models" / "hopper.xml"
HOP = ROOT / "examples" / "hopper_hop.toml"
CROUCH = (0.0, -0.11315809, -0.53139819, -0.3, -0.6, 0.36860181)  # heel and toe on z = 0
EYE = tuple(tuple(float(i == j) for j in range(6)) for i in range(6))


def _standing(duration: float = 1.5) -> Problem:
    rest = tuple(Keyframe(t, EYE, (0.0,) * 6, "rest", 1) for t in (0.0, duration))
    return Problem(
        model=stc_mj.load_model(HOPPER),
        duration=duration,
        initial_qpos=CROUCH,
        final_qpos=CROUCH,
        ctrl_lower=(-1.0,) * 3,
        ctrl_upper=(1.0,) * 3,
        keyframes=rest,
        name="hopper_stand",
        objective="effort",
        contact=Contact(("heel", "toe"), 0.9),
        phases=(Phase("stance", duration, ("heel", "toe")),),
    )


@pytest.fixture(scope="module")
def standing():
    """The hopper standing still in its crouch for 1.5 s (60 partitions), solved once."""
    return stc_mj.solve(_standing(), SolveOptions(partitions=60))


def test_an_explicit_ctrl_rate_weight_weights_the_contact_rate_cost():
    """With contact phases the rate regulariser (controls and floor forces) takes the user's
    ctrl_rate_weight when given (it was replaced by the built-in 1e-5, silently), and the
    solution records it. The weight works as a weight should: on the standing hopper the
    controls' rate integral falls as it grows (measured 0.0101 / 0.0070 / 0.0041 at 0 / 1e-3 /
    1e-2) and the effort rises (0.004060 / 0.004074 / 0.004200), each step beyond IPOPT's
    tolerance."""
    rates, efforts = [], []
    for w in (0.0, 1e-3, 1e-2):
        sol = stc_mj.solve(_standing(), SolveOptions(partitions=60, ctrl_rate_weight=w))
        assert sol.status is stc_mj.Status.CONVERGED, sol.message
        assert sol.ctrl_rate_weight == w
        tr = sol.trajectory
        span = 2.0  # ctrl -1 .. 1
        rates.append(float(np.sum((np.diff(tr.ctrl, axis=0) / span) ** 2 / np.diff(tr.t)[:, None])))
        efforts.append(sol.objective)
    assert rates[0] > 1.2 * rates[1] > 1.2 * 1.2 * rates[2], rates
    assert efforts[0] < efforts[1] < efforts[2], efforts
    assert efforts[1] - efforts[0] > 1e-6 and efforts[2] - efforts[1] > 1e-6, efforts


def test_schedule_is_checked_with_one_line_errors():
    base = _standing(1.0)
    kw = {f: getattr(base, f) for f in ("model", "duration", "initial_qpos", "final_qpos")}
    kw |= {"ctrl_lower": base.ctrl_lower, "ctrl_upper": base.ctrl_upper}
    c = Contact(("heel", "toe"), 0.9)
    cases = [
        ({"phases": (Phase("stance", 1.0, ("heel",)),)}, "phases need contact"),
        ({"contact": c}, "give the phases too"),
        ({"contact": c, "phases": (Phase("stance", 0.7, ("heel",)),)}, "must agree"),
        (
            {"contact": c, "phases": (Phase("stance", 1.0, ("foot",)),)},
            "site 'foot' is not a contact site",
        ),
        ({"contact": Contact(("nose",)), "phases": (Phase("stance", 1.0, ("nose",)),)}, "nose"),
        (
            {"contact": c, "phases": (Phase("stance", 1.0, ("heel",)),), "initial_qpos": (0,) * 6},
            "not on the floor",
        ),
    ]
    for extra, words in cases:
        with pytest.raises(ValueError, match=words) as err:
            Problem(**(kw | extra))
        assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="kind 'hop' is unknown"):
        Phase("hop", 0.1)
    with pytest.raises(ValueError, match="flight phase touches nothing"):
        Phase("flight", 0.1, ("heel",))
    with pytest.raises(ValueError, match=r"friction must be in \(0, 10\]"):
        Contact(("heel",), friction=0.0)


def test_phase_boundaries_must_be_mesh_nodes():
    """0.45 s is not a node at 10 partitions of 1 s: refused before solving, naming a fit."""
    c = Contact(("heel", "toe"), 0.9)
    phases = (Phase("stance", 0.45, ("heel", "toe")), Phase("stance", 0.55, ("heel", "toe")))
    assert fitting_partitions(phases, 1.0, 10) == 20
    p = _standing(1.0)
    p = Problem(**{**p.__dict__, "contact": c, "phases": phases})
    with pytest.raises(ValueError, match="partitions = 20 fits"):
        stc_mj.solve(p, SolveOptions(partitions=10))


def test_point_schedule_on_a_hermite_simpson_mesh():
    """Stance, toe-off, flight, landing at 20 partitions of 1 s: the boundary nodes carry no
    force (the quadrature spreads a node's force into the flight interval next to it) but
    belong to the stance; the landing node is a touchdown."""
    c = Contact(("heel", "toe"))
    phases = (
        Phase("stance", 0.3, ("heel", "toe")),
        Phase("stance", 0.1, ("toe",)),
        Phase("flight", 0.2),
        Phase("stance", 0.4, ("heel", "toe")),
    )
    lay = get_transcription("hermite_simpson").layout(1.0, 20)
    s = point_schedule(c, phases, lay.t, lay.is_node, 20)
    t = lay.t
    heel, toe = 0, 1
    k = lambda x: int(np.argmin(np.abs(t - x)))  # noqa: E731
    assert s.stance[k(0.3), heel] and not s.active[k(0.3), heel]  # heel's take-off node
    assert s.stance[k(0.4), toe] and not s.active[k(0.4), toe]  # toe's take-off node
    assert not s.stance[k(0.5), :].any()  # flight
    assert s.touchdown == ((k(0.6),), (k(0.6),))
    assert not s.active[k(0.6), :].any() and s.active[k(0.65), :].all()
    assert s.active[0].all() and s.active[-1].all()  # t = 0 and T: no flight next to them


def test_contact_force_term_agrees_with_mujocos_own_jacobian():
    """qfrc_contact (CasADi kinematics) against mj_applyFT (MuJoCo's J^T f of a force at a
    point) at random hopper states: 1e-9 relative, the size of a double's round-off in
    sums of O(100) terms."""
    model = stc_mj.load_model(HOPPER)
    m = model.mj
    d = mujoco.MjData(m)
    sites = tuple(model.kinematics.site_names.index(s) for s in ("heel", "toe"))
    fn = qfrc_contact(model, sites)
    rng = np.random.default_rng(14)
    for _ in range(20):
        q = rng.uniform(-1, 1, m.nq)
        f = rng.normal(0, 100, (2, 3))
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        expected = np.zeros(m.nv)
        for s, fs in zip(sites, f, strict=True):
            out = np.zeros(m.nv)
            mujoco.mj_applyFT(m, d, fs, np.zeros(3), d.site_xpos[s], int(m.site_bodyid[s]), out)
            expected += out
        got = np.array(fn(q, f.ravel())).ravel()
        assert np.abs(got - expected).max() <= 1e-9 * np.abs(expected).max()


def test_residual_with_contact_vanishes_on_mujocos_forward_dynamics():
    """The MuJoCo backend's residual minus J^T f is 0 where MuJoCo's forward dynamics, with
    the same forces applied at the sites (xfrc_applied), gives qacc: 1e-8 of the weight, the
    forward-inverse round trip's precision (MUJOCO-CASADI-NOTES: 1e-14 relative)."""
    model = stc_mj.load_model(HOPPER)
    m = model.mj
    d = mujoco.MjData(m)
    sites = tuple(model.kinematics.site_names.index(s) for s in ("heel", "toe"))
    jtf = qfrc_contact(model, sites)
    residual = MujocoResidual("r", m, 1, second_order=False)
    weight = float(m.body_mass.sum() * 9.81)
    rng = np.random.default_rng(15)
    lo = np.where(m.jnt_limited, m.jnt_range[:, 0], -1.0)
    hi = np.where(m.jnt_limited, m.jnt_range[:, 1], 1.0)
    for _ in range(10):  # inside the joint ranges: MuJoCo's limits would push otherwise
        q, v = rng.uniform(lo, hi), rng.uniform(-1, 1, m.nv)
        u, f = rng.uniform(-1, 1, m.nu), rng.normal(0, weight / 2, (2, 3))
        d.qpos[:], d.qvel[:], d.ctrl[:] = q, v, u
        d.xfrc_applied[:] = 0
        mujoco.mj_kinematics(m, d)
        for s, fs in zip(sites, f, strict=True):
            b = int(m.site_bodyid[s])
            mujoco.mj_forward(m, d)
            arm = d.site_xpos[s] - d.xipos[b]
            d.xfrc_applied[b, :3] += fs
            d.xfrc_applied[b, 3:] += np.cross(arm, fs)
        mujoco.mj_forward(m, d)
        r = np.array(residual(np.concatenate([q, v, d.qacc, u]))).ravel()
        r -= np.array(jtf(q, f.ravel())).ravel()
        assert np.abs(r).max() <= 1e-8 * weight


def test_symbolic_witness_agrees_on_the_contact_residual():
    """The independent witness: on the lamp (a planar chain) with forces at its base and tip
    sites, the symbolic backend's residual (its own Lagrangian and planar site geometry)
    minus its J^T f agrees with the MuJoCo backend's to 1e-8 relative at random states."""
    model = stc_mj.load_model()
    m = model.mj
    sym = symbolic_model(planar_chain(m))
    sites = tuple(model.kinematics.site_names.index(s) for s in ("base", "tip3"))
    mj_res = MujocoResidual("r", m, 1, second_order=False)
    mj_jtf, sym_jtf = qfrc_contact(model, sites), planar_qfrc_contact(sym, sites)
    rng = np.random.default_rng(16)
    for _ in range(20):
        z = np.concatenate(
            [rng.uniform(-1, 1, m.nq), rng.uniform(-3, 3, 2 * m.nv), rng.uniform(0, 1, m.nu)]
        )
        q = z[: m.nq]
        f = rng.normal(0, 5, (2, 3))
        f[:, 1] = 0.0  # the planar chain's plane: y does no work (it has no y dof)
        a = np.array(mj_res(z)).ravel() - np.array(mj_jtf(q, f.ravel())).ravel()
        b = np.array(sym.residual(z)).ravel() - np.array(sym_jtf(q, f.ravel())).ravel()
        assert np.abs(a - b).max() <= 1e-8 * max(np.abs(a).max(), 1.0)


def test_standing_plan_holds_the_pose_with_the_weight_on_both_feet(standing):
    """Standing from rest to rest: converged; the floor's impulse balances gravity's over the
    motion (integral of sum f_z - m g = change of vertical momentum = 0, by the scheme's own
    quadrature), forces inside the friction cone, the feet on the floor at the nodes."""
    sol = standing
    assert sol.status.value == "converged", sol
    f = sol.trajectory.contact_force
    assert f is not None and f.shape == (sol.trajectory.t.size, 2, 3)
    weight = float(sol.model.mj.body_mass.sum() * 9.81)
    lay = get_transcription(sol.options.transcription).layout(1.5, sol.options.partitions)
    impulse = float(lay.weights @ (f[:, :, 2].sum(axis=1) - weight))
    # the dynamics rows hold to the solver's tolerance (~1e-6 N): 1e-5 of m g T is generous
    assert abs(impulse) <= 1e-5 * weight * 1.5, impulse
    assert (f[:, :, 2] >= -1e-9).all()
    assert (np.abs(f[:, :, 0]) <= 0.9 * f[:, :, 2] + 1e-6).all()
    assert np.abs(f[:, :, 1]).max() == 0.0  # a model in the x-z plane: no y force at all
    kin, n = sol.model.kinematics, sol.trajectory.t.size
    sites = np.array(kin.site_positions.map(n)(sol.trajectory.qpos.T))  # (3, n * nsite)
    heel_toe = [kin.site_names.index(s) for s in ("heel", "toe")]
    nodes = sol.trajectory.is_node
    zs = sites[2].reshape(n, -1)[:, heel_toe]
    assert np.abs(zs[nodes]).max() <= 1e-7  # pinned at the nodes (constraint tolerance)


@pytest.fixture(scope="module")
def standing_validation(standing):
    """MuJoCo's judgement of the standing plan, validated once."""
    return stc_mj.validate(standing)


def test_standing_still_stabilised_with_contacts_on_within_a_centimetre(
    standing, standing_validation
):
    """The first target of the contact judge: the hopper standing still in its crouch for
    1.5 s, replayed with MuJoCo's contacts on and the stabilising tracker, stays within 1 cm
    and 1 deg of the plan (the verdict's defaults), and the floor force agrees with the plan's
    within 10% of the weight; open loop it would need no more than MuJoCo's rounding to leave."""
    v = standing_validation
    assert v.contact is not None
    st = v.contact.stabilised
    assert st.max_position_m <= 0.01 and st.max_angle_deg <= 1.0, v.reasons
    assert v.contact.report.interval_force_rms_of_weight <= 0.1
    assert v.verdict.value == "realisable", v.reasons
    d = v.to_dict()
    assert d["replay_kind"].startswith("stabilised")
    assert d["invariant_drift"] is None  # the floor's impulses change the momentum: not reported
    assert d["contact"]["settings"]["timeconst_s"] == pytest.approx(standing.h / 5)
    # standing still, no site drifts: the damping stays at h / 5
    assert d["contact"]["settings"]["damping_timeconst_needed_s"] is None
    assert d["contact"]["resting_offset_m"] > 0
    # Standing still, the stabilised replay does not depend on the judge's step: at half the
    # physics step it agrees to 1e-3 of the limits (measured 4e-5; the verdict needs 0.1).
    sc = d["contact"]["step_check"]
    assert sc["share_of_limits"] < 1e-3, sc
    assert not any("depends on its own step" in r for r in v.reasons)


LAMP_STAND = """
name = "lamp_stand"
duration = 1.2
partitions = 48
objective = "power"

[figure]
lengths = [0.3, 0.5, 0.5, 0.2]
radii = [0.04, 0.02, 0.02, 0.05]
densities = [2700.0, 2700.0, 2700.0, 1000.0]
feet = true
rest_angles = [0.0, 68.75, -57.3]

[contact]
sites = ["heel", "toe"]

[[phases]]
kind = "stance"
duration = 1.2

[initial]
qpos = [0.0, 0.041, 0.0, 2.0071286, -1.0471976, 1.3962634]

[initial.velocity]
qvel = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]

[final]
qpos = [0.0, 0.041, 0.0, 2.0071286, -1.0471976, 1.3962634]

[final.velocity]
qvel = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
"""


def test_springs_alone_move_a_builder_lamp_on_its_foot(tmp_path):
    """A Luxo lamp from the figure builder (9 kg; foot, two arms, head) whose only actuators
    are the thesis's variable-stiffness springs (torque = k (rest - angle), k >= 0) goes from a
    Z crouch back to it in 1.2 s with both feet on the floor; the least-power plan swings the
    head by 78 deg on the way (springs 0.35-2.6 N.m/rad, below the resolution bounds 2.09, 3.32,
    0.67). Judged with contacts on: open loop the Z tips (measured 1.1 deg); the stabiliser,
    which can only stiffen or soften the springs, follows within 0.01 mm and 0.01 deg
    (measured 6 um, 0.002 deg; 22 um, 0.008 deg with the judge's softer contact spring, within
    the feet's own compression: their penetration varies by 44 um as the load moves between
    heel and toe) with corrections below 1% of the 0..1000 N.m/rad range."""
    path = tmp_path / "stand.toml"
    path.write_text(LAMP_STAND)
    sol = stc_mj.solve(stc_mj.load_scenario(path))
    assert sol.status == "converged", sol.message
    q = sol.trajectory.qpos
    assert np.degrees(np.ptp(q[:, 5])) > 45  # it moves: the head swings (measured 78 deg)
    assert sol.trajectory.ctrl.min() > 0  # every spring carries load throughout
    # The stance holds the feet: heel and toe stay on the floor at every node (pinned).
    m = sol.model.mj
    d = mujoco.MjData(m)
    sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, n) for n in ("heel", "toe")]
    for k in np.flatnonzero(sol.trajectory.is_node):
        d.qpos[:] = q[k]
        mujoco.mj_kinematics(m, d)
        assert np.abs(d.site_xpos[sites, 2]).max() < 1e-8  # m: the pins hold to IPOPT's tol
    v = stc_mj.validate(sol)
    assert v.contact is not None
    st, ol = v.contact.stabilised, v.contact.open_loop
    assert ol.max_angle_deg > 0.5  # the Z tips open loop: the judge needs its stabiliser
    # the plan is rigid, MuJoCo's contact a spring: the base may follow the feet's compression
    depth = st.penetration[np.isfinite(st.penetration)]
    assert st.max_position_m <= np.ptp(depth) and st.max_position_m < 1e-4, v.reasons
    assert st.max_angle_deg < 0.01, v.reasons
    assert max(st.max_correction) < 0.01
    assert v.verdict.value == "realisable", v.reasons


def test_run_folder_keeps_the_contact_forces_and_phases(standing, tmp_path):
    out = tmp_path / "run"
    stc_mj.save_run(standing, out)
    back = stc_mj.load_run(out)
    np.testing.assert_array_equal(back.trajectory.contact_force, standing.trajectory.contact_force)
    assert back.problem.phases == standing.problem.phases
    assert back.problem.contact == standing.problem.contact
    summary = json.loads((out / "summary.json").read_text())
    assert summary["contact_sites"] == ["heel", "toe"]
    phase = {"kind": "stance", "sites": ["heel", "toe"], "start_s": 0.0, "end_s": 1.5}
    assert summary["phases"] == [phase]


def test_replay_npz_keeps_the_impulses_mujoco_applied(standing, standing_validation, tmp_path):
    """replay.npz keeps contact_impulse, the floor's impulse on each site over each physics
    step as the integrator applied it. Over the standing replay they carry the hopper: their
    sum is m g T plus the change of its momentum, to 1e-9 of m g T (measured 5e-14: Newton's
    second law for the whole body, whose only other external force is gravity), and the
    replay ends close enough to rest for the sum to be m g T to 1e-5 (measured 4.4e-6)."""
    from stc_mj.validation.report import write_validation

    out = tmp_path / "run"
    stc_mj.save_run(standing, out)
    write_validation(standing_validation, out, plots=False)
    j = standing_validation.contact
    m, st = j.model, j.stabilised
    with np.load(out / "replay.npz") as z:
        impulse = z["contact_impulse"]
        t = z["t"]
    assert impulse.shape == (len(t) - 1, 2, 3)
    np.testing.assert_array_equal(impulse, st.site_impulse)
    d = mujoco.MjData(m)

    def momentum(k: int) -> np.ndarray:
        d.qpos[:], d.qvel[:] = st.qpos[k], st.qvel[k]
        mujoco.mj_forward(m, d)
        mujoco.mj_subtreeVel(m, d)
        return m.body_subtreemass[0] * d.subtree_linvel[0]

    mass = float(m.body_subtreemass[0])
    span = float(t[-1] - t[0])
    mgt = mass * -m.opt.gravity * span  # (0, 0, m g T) N.s
    change = momentum(len(t) - 1) - momentum(0)
    total = impulse.sum(axis=(0, 1))
    np.testing.assert_allclose(total, mgt + change, rtol=0, atol=1e-9 * mgt[2])
    assert abs(total[2] - mgt[2]) <= 1e-5 * mgt[2]


def test_force_arrows_draw_the_plans_and_mujocos_floor_force(
    standing, standing_validation, tmp_path
):
    """The viewer's and renderer's floor-force arrows: at a stance time one arrow per site for
    the plan and one for MuJoCo's replay, each from its site along its force, as long as the
    force times the scale (geoms hold float32: 1e-6 relative). Mid-stance the plan carries the
    weight, so its arrows' vertical lengths add up to the scale of one weight (0.15 x the
    model's extent) within 2% (the plan sways to save effort: its floor force is 0.988 to 1.061
    weights over the motion, 0.991 at t = 0.7 s)."""
    from stc_mj.validation.report import write_validation
    from stc_mj.viewer.forces import ARROW_PER_WEIGHT, contact_arrows
    from stc_mj.viewer.playback import load_run as load_playback
    from stc_mj.viewer.playback import planned_pose

    out = tmp_path / "run"
    stc_mj.save_run(standing, out)
    write_validation(standing_validation, out, plots=False)
    run = load_playback(out)
    assert run.replay is not None and run.replay.contact_force is not None
    model = run.solution.model.mj
    arrows = contact_arrows(run, model)
    assert arrows is not None
    t = 0.7
    data = mujoco.MjData(model)
    data.qpos[:] = planned_pose(run.solution, t)[0]
    mujoco.mj_kinematics(model, data)
    scene = mujoco.MjvScene(model, 50)
    assert arrows.draw(scene, data, t) == 4
    planned, replayed = arrows.forces_at(t)
    assert replayed is not None
    k = np.searchsorted(run.replay.t, t, side="right") - 1
    np.testing.assert_array_equal(replayed, run.replay.contact_force[k])
    for g, f in zip(scene.geoms[:4], [*planned, *replayed], strict=True):
        length = np.linalg.norm(f) * arrows.metres_per_newton
        assert g.size[2] == pytest.approx(length, rel=1e-6)
        np.testing.assert_allclose(g.mat[:, 2], f / np.linalg.norm(f), atol=1e-6)
    starts = np.array([g.pos for g in scene.geoms[:4]])
    sites = data.site_xpos[arrows.sites]
    np.testing.assert_allclose(starts, np.vstack([sites, sites + (0, -0.01, 0)]), atol=1e-6)
    vertical = sum(g.size[2] * g.mat[2, 2] for g in scene.geoms[:2])
    one_weight = ARROW_PER_WEIGHT * model.stat.extent
    assert vertical == pytest.approx(one_weight, rel=0.02)
    # a contact-free run has no arrows
    free = tmp_path / "free"
    stc_mj.save_run(stc_mj.solve(stc_mj.get_example("MPA1c"), SolveOptions(partitions=8)), free)
    assert contact_arrows(load_playback(free), model) is None


def test_scenario_contact_tables_are_checked(tmp_path):
    text = HOP.read_text().replace("models/hopper.xml", str(HOPPER))
    cases = [
        (text.replace('sites = ["heel", "toe"]\nfriction', "friction"), "contact.sites"),
        (text.replace('kind = "flight"', 'kind = "flight"\nsites = ["toe"]'), "a flight touches"),
        (text.replace('kind = "flight"', 'kind = "glide"'), "phases[3].kind"),
        (text.replace("duration = 0.3\n", "duration = 0.35\n"), "must agree"),
    ]
    for i, (bad, words) in enumerate(cases):
        path = tmp_path / f"bad{i}.toml"
        path.write_text(bad)
        with pytest.raises(ValueError, match=words.replace("[", r"\[")) as err:
            stc_mj.load_scenario(path)
        assert "\n" not in str(err.value)


@pytest.mark.slow
@pytest.mark.parametrize("transcription", ["hermite_simpson", "trapezoidal"])
def test_hopper_hop_plan(transcription, hop):
    """The example hop (0.3 m, 1.5 s, 60 partitions, toe-off, 0.3 s flight) converges with
    both transcriptions; the plan keeps its own contact rules. The trapezoidal plan starts
    from the Hermite-Simpson one (77 iterations, 6 s; from the default guess it takes 344
    iterations and 24 s, README, Contact: too long for CI on every stop)."""
    sc = stc_mj.load_scenario(HOP)
    if transcription == "hermite_simpson":
        sol = hop
    else:
        sol = stc_mj.solve(sc.replace(transcription=transcription), warm=hop)
    assert sol.status.value == "converged", sol
    f = sol.trajectory.contact_force
    t = sol.trajectory.t
    flight = (t > 0.6 + 1e-9) & (t < 0.9 - 1e-9)
    assert np.abs(f[flight]).max() == 0.0  # bounds fix them to 0
    heel_air = (t > 0.5 + 1e-9) & (t < 0.9 - 1e-9)
    assert np.abs(f[heel_air, 0]).max() == 0.0
    assert (np.abs(f[:, :, 0]) <= 0.9 * f[:, :, 2] + 1e-6).all()
    assert 0 <= sol.objective_regulariser < 0.1 * sol.objective  # reported apart, and small
    kin = sol.model.kinematics
    mid = int(np.argmin(np.abs(t - 0.75)))
    z = np.array(kin.site_positions(sol.trajectory.qpos[mid]))[2]
    feet = [kin.site_names.index(s) for s in ("heel", "toe")]
    # mid-flight both feet are above the 5 mm clearance the scenario asks (to the solver's
    # tolerance): without it the optimiser skimmed the toe 0.5 mm over the floor
    assert z[feet].min() >= 0.005 - 1e-6


@pytest.mark.slow
def test_hopper_hop_realisable_with_contacts_on(hop, hop_validation):
    """Issue 14's row for the hop's stabilised replay with MuJoCo's contacts on, each number
    against its target: every take-off and landing within one mesh step of the plan's; the
    root within 2 cm over the motion and 1 cm at the end; angles within 3 deg; penetration and
    slip within 2 mm; the stance force within 10% of the weight (RMS over the intervals);
    and the replay not the simulator's: at half the physics step it agrees to 0.1 of the
    limits. The verdict's reason quotes the validation's headline deviations (one measure: the
    model's coordinates, the root's distance and the hinges). Measured: take-offs 2.7 / -2.3
    ms, landings 22.9 / 18.4 ms late; root 0.11 cm (0.093 cm in x or z alone; 0.045 at the
    end), 0.70 deg; penetration 0.23 mm, slip 0.85 / 0.86 mm, force 7.5%; the step check 0.015
    of the limits (README, Contact)."""
    sol, v = hop, hop_validation
    j = v.contact
    assert j is not None
    h = sol.h
    for s in j.report.sites:
        for plan, got in ((s.planned_takeoff_s, s.takeoff_s), (s.planned_landing_s, s.landing_s)):
            for t in plan:
                assert any(abs(x - t) <= h + 1e-9 for x in got), (s.site, plan, got)
        assert s.max_penetration_m <= 0.002, s
        assert s.max_slip_m <= 0.002, s
    assert v.max_base_deviation_m <= 0.02 and j.stabilised.max_position_m <= 0.02
    assert j.report.final_position_error_m <= 0.01
    assert j.stabilised.max_angle_deg <= 3.0
    assert j.report.interval_force_rms_of_weight <= 0.10
    sc = j.step_check
    assert sc is not None and sc["timestep_s"] == pytest.approx(j.model.opt.timestep / 2)
    assert sc["share_of_limits"] is not None and sc["share_of_limits"] <= 0.1, sc
    assert v.verdict.value == "realisable", v.reasons
    headline = f"{v.max_base_deviation_m:.3g} m / {v.max_angle_deviation_deg:.3g} deg"
    assert headline in v.reasons[0], (headline, v.reasons)
    # The damping the plan needs: MuJoCo's predicted drift over any planned stance at most
    # half the 2 mm slip limit (13 mm at the default h / 5; the choice is recorded).
    assert j.drift is not None and j.drift.stance_drift_m.max() <= 0.5 * 0.002 * (1 + 1e-9)
    needed = j.settings["damping_timeconst_needed_s"]
    assert needed is not None and j.settings["timeconst_s"] == pytest.approx(needed)
    assert needed < h / 5


@pytest.mark.slow
def test_mujocos_contact_drifts_with_its_damping_time_constant(hop):
    """Why the judge chooses the contact's damping from the plan: MuJoCo holds a contact
    through J qacc = -b J v - k r, without the contact point's J'v, so a site of a pivoting foot
    drifts at about J'v / b. The hop's toe, open loop over its toe-only stance (0.5-0.6 s):
    the slide halves with the solref time constant (b = 2 / (dmax timeconst)), measured
    1.65 / 0.85 / 0.43 mm at 5 / 2.5 / 1.25 ms, and the J'v / b term of `predicted_drift`
    accounts for 70-80% of it (measured 73-75%; the rest is the soft constraint's own
    compliance). Ratios within 10% of 2; shares within 0.6..1."""
    from stc_mj.validation.contact_drift import predicted_drift
    from stc_mj.validation.contact_judge import reference
    from stc_mj.validation.contact_model import contact_model
    from stc_mj.validation.contact_replay import track_contact

    sol = hop
    p = sol.problem
    assert p.contact is not None
    slides = []
    for tau in (0.005, 0.0025, 0.00125):
        m, _ = contact_model(sol.model, sol.h, p.contact.sites, p.contact.floor, tau)
        ref, _ = reference(sol, m)
        open_loop = track_contact(m, ref, feedback=False)
        pred = predicted_drift(m, ref)
        dt = m.opt.timestep
        a, b = round(0.5 / dt), round(0.6 / dt)
        toe = p.contact.sites.index("toe")
        slide = open_loop.site_pos[b - 1, toe, 0] - open_loop.site_pos[a, toe, 0]
        predicted = float(np.trapezoid(pred.velocity[a:b, toe, 0], dx=dt))
        assert slide < 0 and predicted < 0  # the toe slides back as the foot pivots
        assert 0.6 <= predicted / slide <= 1.0, (tau, slide, predicted)
        slides.append(slide)
    for coarse, fine in zip(slides, slides[1:], strict=False):
        assert coarse / fine == pytest.approx(2.0, rel=0.1), slides


@pytest.mark.slow
def test_a_late_landing_names_its_launch(hop, hop_validation):
    """The launch report: the replay's centre-of-mass velocity minus the plan's at the take-off
    and its position minus the plan's at the planned landing, as MuJoCo computes them; in the
    replay's flight no floor force acts, so its centre of mass is ballistic (to 1e-6 m: RK4
    integrates constant gravity exactly), which is why no tracker can undo a launch error. A
    landing outside one mesh step says how far the flight's launch was off and how fast
    MuJoCo's contact let a site drift before it."""
    import dataclasses

    from stc_mj.validation.contact_verdict import ContactLimits, contact_verdict

    j = hop_validation.contact
    assert j is not None
    (f,) = j.launches
    m, ref, st = j.model, j.reference, j.stabilised
    dt = m.opt.timestep
    k0, k1 = round(f["start_s"] / dt), round(f["end_s"] / dt)
    d = mujoco.MjData(m)
    jac = np.zeros((3, m.nv))

    def com(q, v):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_jacSubtreeCom(m, d, jac, 0)
        return d.subtree_com[0].copy(), jac @ v

    (c0, v0), (c1, _) = com(st.qpos[k0], st.qvel[k0]), com(st.qpos[k1], st.qvel[k1])
    assert np.array(f["com_velocity_error_mps"]) == pytest.approx(
        v0 - com(ref.qpos[k0], ref.qvel[k0])[1], abs=1e-12
    )
    assert np.array(f["com_position_error_at_landing_m"]) == pytest.approx(
        c1 - com(ref.qpos[k1], ref.qvel[k1])[0], abs=1e-12
    )
    # the replay's feet are off the floor from 0.5977 s to 0.9177 s (measured): ballistic
    off = max(max(x for x in s.takeoff_s if x < f["end_s"]) for s in j.report.sites)
    on = min(min(x for x in s.landing_s if x > f["start_s"]) for s in j.report.sites)
    assert off <= f["start_s"] + dt and on >= f["end_s"]
    span = (k1 - k0) * dt
    ballistic = c0 + v0 * span + 0.5 * m.opt.gravity * span**2
    assert np.abs(c1 - ballistic).max() < 1e-6
    heel = next(s for s in j.report.sites if s.site == "heel")
    late = dataclasses.replace(heel, landing_s=(f["end_s"] + 0.05,))
    sites = tuple(late if s is heel else s for s in j.report.sites)
    judged = dataclasses.replace(j, report=dataclasses.replace(j.report, sites=sites))
    _, reasons = contact_verdict(hop, judged, ContactLimits(0.01, 1.0, 0.002, 0.002, 0.1))
    (why,) = [r for r in reasons if r.startswith("heel: the planned landing")]
    assert "left with the centre of mass" in why and "drift at up to" in why, why


def test_landing_attitude_cost_weights_the_sites_height_difference():
    import dataclasses

    """The tracker's flight cost (contact_replay.attitude_costs): at a flight state before a
    two-site landing, x' C x is (dz_heel - dz_toe)^2 / tol^2 for a small change of the pose,
    dz from MuJoCo's own kinematics (finite differences, 1e-7 rad: agreement to 1e-4
    relative); zero in a stance and before a one-site landing."""
    from stc_mj.validation.contact_replay import ContactReference, attitude_costs

    m = mujoco.MjModel.from_xml_path(str(HOPPER))
    n, nv = 4, m.nv
    q = np.tile(np.array(CROUCH) + [0, 0.2, 0, 0, 0, 0], (n + 1, 1))  # feet in the air
    force = np.zeros((n + 1, 2, 3))
    force[3:, :, 2] = 50.0  # flight at states 0-2, both sites land at state 3
    ref = ContactReference(
        np.arange(n + 1) * 0.01,
        q,
        np.zeros((n + 1, nv)),
        np.zeros((n, m.nu)),
        force,
        ("heel", "toe"),
        -np.ones(m.nu),
        np.ones(m.nu),
    )
    tol = 3e-4
    cost = attitude_costs(m, ref, tol, 0.05)
    assert cost is not None
    assert np.abs(cost[3:]).max() == 0.0  # stance states carry no attitude cost
    rng = np.random.default_rng(7)
    dq = 1e-7 * rng.standard_normal(nv)
    d = mujoco.MjData(m)
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s) for s in ("heel", "toe")]

    def heights(qq):
        d.qpos[:] = qq
        mujoco.mj_kinematics(m, d)
        return d.site_xpos[ids, 2].copy()

    dz = heights(q[0] + dq) - heights(q[0])
    expected = (dz[0] - dz[1]) ** 2 / tol**2
    x = np.concatenate([dq, np.zeros(nv)])
    assert x @ cost[0] @ x == pytest.approx(expected, rel=1e-4)
    force[3:, 1, 2] = 0.0  # only the heel lands: no pair, no cost
    assert attitude_costs(m, dataclasses.replace(ref, contact_force=force), tol, 0.05) is None


def _free_hop_text(**ranges) -> str:
    """The example hop with phases 1, 3 and 4 free (ranges: phase number -> (min, max) s)."""
    text = HOP.read_text().replace("models/hopper.xml", str(HOPPER))
    blocks = text.split("[[phases]]")
    for i, (lo, hi) in ranges.items():
        head, _, rest = blocks[int(i)].partition("\n[")
        extra = f"free = true\nmin_duration = {lo}\nmax_duration = {hi}\n"
        blocks[int(i)] = head.rstrip("\n") + "\n" + extra + ("\n[" + rest if rest else "")
    return "[[phases]]".join(blocks)


FREE_RANGES = {"1": (0.3, 0.7), "3": (0.2, 0.4), "4": (0.4, 0.8)}


def test_free_phase_durations_are_checked_with_one_line_errors(tmp_path):
    """A free phase needs its range, the range must hold its starting duration (so the ranges
    always allow the motion's duration), one free phase alone is fixed by the others; in a scenario
    the message names the phase's field; keyframes inside the motion and the thesis's finite
    differences are refused before solving."""
    cases = [
        (lambda: Phase("stance", 0.5, ("toe",), True), "needs min_duration and max_duration"),
        (lambda: Phase("stance", 0.5, ("toe",), True, 0.6, 0.8), "0 < min_duration <= duration"),
        (lambda: Phase("stance", 0.5, ("toe",), False, 0.3, 0.8), "need free = true"),
    ]
    for make, words in cases:
        with pytest.raises(ValueError, match=words) as err:
            make()
        assert "\n" not in str(err.value)
    free = Phase("stance", 0.75, ("heel", "toe"), True, 0.5, 1.0)
    fixed = Phase("stance", 0.75, ("heel", "toe"))
    with pytest.raises(ValueError, match="only free phase"):
        Problem(**{**_standing().__dict__, "phases": (free, fixed)})
    path = tmp_path / "bad.toml"
    path.write_text(_free_hop_text(**{"1": (0.3, 0.7)}).replace("max_duration = 0.7\n", ""))
    with pytest.raises(ValueError, match=r"phases\[1\]\.max_duration") as err:
        stc_mj.load_scenario(path)
    assert "\n" not in str(err.value)
    two = (free, Phase("stance", 0.75, ("heel", "toe"), True, 0.5, 1.0))
    inner = Problem(
        **{
            **_standing().__dict__,
            "phases": two,
            "keyframes": (Keyframe(0.7, EYE, CROUCH, "middle", 0),),
        }
    )
    with pytest.raises(ValueError, match="keyframe 'middle' at t = 0.7 s"):
        stc_mj.solve(inner, SolveOptions(partitions=60))
    thesis = Problem(**{**_standing().__dict__, "phases": two})
    with pytest.raises(ValueError, match="free phase durations need trapezoidal"):
        stc_mj.solve(thesis, SolveOptions(partitions=60, transcription="thesis_fd"))


@pytest.fixture(scope="module")
def hop():
    """The example hop as written (Hermite-Simpson, 60 partitions), solved once."""
    return stc_mj.solve(stc_mj.load_scenario(HOP))


@pytest.fixture(scope="module")
def hop_validation(hop):
    """MuJoCo's judgement of the example hop, once."""
    return stc_mj.validate(hop)


@pytest.fixture(scope="module")
def free_hop(tmp_path_factory, hop):
    """The example hop with the crouch, the flight and the landing free, warm-started from the
    fixed-schedule hop (a feasible point of the free problem), and that fixed hop."""
    path = tmp_path_factory.mktemp("free") / "free_hop.toml"
    path.write_text(_free_hop_text(**FREE_RANGES))
    sc = stc_mj.load_scenario(path)
    return stc_mj.solve(sc.problem, sc.options, warm=hop), hop


@pytest.mark.slow
def test_free_phase_durations_choose_the_schedule(free_hop, tmp_path):
    """The hop with three free phases converges within issue 14's 300 iterations; the solved
    durations add up to the motion's 1.5 s (1e-9 s, the sum is an equality IPOPT holds to
    its tolerance) within their ranges; starting from the fixed schedule, which the free
    problem allows, the optimiser ends no worse than it (1e-6 relative, the solver's
    tolerance). The solved times are real: in the flight the centre of mass falls with g at
    them (fitted to the plan's points, 1e-3 relative: the plan's own discretisation gives
    1.2e-4; read on the starting mesh's times it would be 3% off). The run folder keeps the
    free phases and the solved mesh."""
    sol, fixed = free_hop
    assert sol.status.value == "converged", sol
    assert sol.iterations <= 300
    durations = np.array([ph.duration for ph in sol.phases])
    assert abs(durations.sum() - 1.5) <= 1e-9
    for ph, d in zip(sol.problem.phases, durations, strict=True):
        if ph.free:
            assert ph.min_duration - 1e-9 <= d <= ph.max_duration + 1e-9
        else:
            assert d == pytest.approx(ph.duration, abs=1e-12)
    assert not np.allclose(durations, [0.5, 0.1, 0.3, 0.6], atol=1e-3)  # it did choose
    assert sol.objective <= fixed.objective * (1 + 1e-6), (sol.objective, fixed.objective)
    m = sol.model.mj
    d = mujoco.MjData(m)
    start = sum(durations[:2])
    end = start + durations[2]
    tr = sol.trajectory
    flight = (tr.t > start + 1e-9) & (tr.t < end - 1e-9)
    com = []
    for q in tr.qpos[flight]:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        com.append(d.subtree_com[0, 2])
    g_fit = 2 * np.polyfit(tr.t[flight], com, 2)[0]
    assert g_fit == pytest.approx(-9.81, rel=1e-3)
    out = tmp_path / "run"
    stc_mj.save_run(sol, out)
    back = stc_mj.load_run(out)
    assert back.problem.phases == sol.problem.phases
    np.testing.assert_allclose(back.layout.step_lengths, sol.layout.step_lengths, rtol=1e-12)
    summary = json.loads((out / "summary.json").read_text())
    ends = [row["end_s"] for row in summary["phases"]]
    np.testing.assert_allclose(ends, np.cumsum(durations), atol=1e-12)


@pytest.mark.slow
def test_a_flight_that_does_not_keep_its_momentum_is_named(hop, hop_validation):
    """The plan's own flight invariants: the hop's flight keeps its momentum to 1% of M v
    (measured 0.3%: the discretisation); a plan whose base rises 0.3 m/s too fast at one point
    of its flight (15.8 kg x 0.3 m/s = 4.7 N.s, 15% of M v) is beyond the 5% limit, and the
    verdict's reason names the flight."""
    import dataclasses

    from stc_mj.validation.contact_judge import flight_drifts
    from stc_mj.validation.contact_verdict import ContactLimits, contact_verdict

    sol = hop
    (f,) = flight_drifts(sol)
    assert max(f["momentum_x_Ns"], f["momentum_z_plus_Mgt_Ns"]) <= 0.01 * f["momentum_scale_Ns"]
    tr = sol.trajectory
    k = int(np.flatnonzero((tr.t > f["start_s"] + 0.05) & (tr.t < f["end_s"] - 0.05))[0])
    qvel = tr.qvel.copy()
    qvel[k, 1] += 0.3  # rootz
    bad = dataclasses.replace(sol, trajectory=dataclasses.replace(tr, qvel=qvel))
    (g,) = flight_drifts(bad)
    assert g["momentum_z_plus_Mgt_Ns"] == pytest.approx(4.75, rel=0.05)
    assert g["momentum_z_plus_Mgt_Ns"] > 0.05 * g["momentum_scale_Ns"]
    assert hop_validation.contact is not None
    j = dataclasses.replace(hop_validation.contact, flights=(g,))
    lim = ContactLimits(0.01, 1.0, 0.002, 0.002, 0.1)
    _, reasons = contact_verdict(bad, j, lim)
    assert any("does not keep its momentum" in r for r in reasons), reasons


def test_warm_start_carries_the_contact_forces(standing):
    """A contact solve warm-started from its own answer starts at the optimum: its forces are
    resampled too (the weight-sharing guess would be off), so IPOPT needs few iterations."""
    again = stc_mj.solve(standing.problem, standing.options, warm=standing)
    assert again.status.value == "converged"
    assert again.iterations <= max(5, standing.iterations // 3), (again, standing)
    # the same optimum: forces agree to the solver's tolerance scale (1e-3 of the weight)
    weight = float(standing.model.mj.body_mass.sum() * 9.81)
    diff = np.abs(again.trajectory.contact_force - standing.trajectory.contact_force).max()
    assert diff <= 1e-3 * weight


def test_a_model_without_contacts_is_refused_before_solving():
    """The packaged lamp's MJCF disables contacts: a contact plan on it could be solved but
    never judged, so it is refused at once (one line saying why)."""
    lamp = stc_mj.get_example("MPA1c").problem
    p = Problem(
        model=lamp.model,
        duration=1.0,
        initial_qpos=lamp.initial_qpos,
        final_qpos=lamp.initial_qpos,
        ctrl_lower=lamp.ctrl_lower,
        ctrl_upper=lamp.ctrl_upper,
        contact=Contact(("base",)),
        phases=(Phase("stance", 1.0, ("base",)),),
    )
    with pytest.raises(ValueError, match="disables MuJoCo's contacts") as err:
        stc_mj.solve(p, SolveOptions(partitions=8))
    assert "\n" not in str(err.value)


def test_phase_overlay_names_the_phase_at_a_time():
    """The viewer's and renderer's overlay line: the later phase at a boundary."""
    from stc_mj.phases import phase_at

    phases = stc_mj.load_scenario(HOP).problem.phases
    assert phase_at(phases, 0.0) == "stance on heel, toe (1/4, 0-0.5 s)"
    assert phase_at(phases, 0.5) == "stance on toe (2/4, 0.5-0.6 s)"
    assert phase_at(phases, 0.75) == "flight (3/4, 0.6-0.9 s)"
    assert phase_at(phases, 1.5) == "stance on heel, toe (4/4, 0.9-1.5 s)"
    assert phase_at((), 0.3) == ""


def test_stance_pins_have_no_repeated_rows_where_two_stances_share_a_site():
    """The hop's crouch (heel, toe) hands the toe over to the toe-only push-off at a shared
    node: the push-off must not pin the toe there again (the same rows twice break the
    constraint qualification; the springs-only lamp hop stalled at 1500 iterations with its
    dual infeasibility on the shared node's velocity). The pins' Jacobian at the starting point
    has full row rank (singular values above 1e-9 of the largest)."""
    scenario = stc_mj.load_scenario(HOP)
    nlp = build_nlp(scenario.problem, scenario.options)
    rows = [i for i, b in enumerate(nlp.blocks) if b.startswith("stance")]
    jac = ca.Function("j", [nlp.w], [ca.jacobian(nlp.g[rows], nlp.w)])
    sv = np.linalg.svd(np.array(jac(nlp.x0)), compute_uv=False)
    assert len(rows) > 0 and sv.min() > 1e-9 * sv.max()
    nlp.release()
