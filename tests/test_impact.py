"""Landings with an impact (`[contact] landing = "impact"`, nlp/impact.py): the hopper dropped
flat onto the floor against the closed-form inelastic impact from MuJoCo's own mass matrix and
site Jacobians, the impulse against the change of momentum, the symbolic witness, the run
folder, the sampling of the flight's last interval, and the guess from a rollout."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import casadi as ca
import mujoco
import numpy as np
import pytest

import stc_mj
from stc_mj.figure import Figure, build_xml
from stc_mj.guesses import initial_guess
from stc_mj.nlp.build import build_nlp
from stc_mj.options import SolveOptions
from stc_mj.phases import Contact, Phase
from stc_mj.problem import Keyframe, Problem
from stc_mj.transcription import get_transcription
from stc_mj.validation.contact_judge import reference as contact_reference
from stc_mj.validation.contact_model import contact_model
from stc_mj.validation.contact_replay import scheduled

ROOT = Path(__file__).resolve().parent.parent
HOPPER = ROOT / "examples" / "models" / "hopper.xml"
CROUCH = (0.0, -0.11315809, -0.53139819, -0.3, -0.6, 0.36860181)  # heel and toe on z = 0
EYE = tuple(tuple(float(i == j) for j in range(6)) for i in range(6))
FLIGHT, STANCE = 0.2, 0.4  # s
G = 9.81


def _drop(landing: str = "impact", partitions: int = 30) -> tuple[Problem, SolveOptions]:
    """The hopper in its crouch, at rest 0.196 m up (a 0.2 s fall), falls flat onto the floor
    and comes to rest there in the same crouch."""
    up = list(CROUCH)
    up[1] += 0.5 * G * FLIGHT**2
    rest = tuple(Keyframe(t, EYE, (0.0,) * 6, "rest", 1) for t in (0.0, FLIGHT + STANCE))
    problem = Problem(
        model=stc_mj.load_model(HOPPER),
        duration=FLIGHT + STANCE,
        initial_qpos=tuple(up),
        final_qpos=CROUCH,
        ctrl_lower=(-1.0,) * 3,
        ctrl_upper=(1.0,) * 3,
        keyframes=rest,
        name="hopper_drop",
        objective="effort",
        contact=Contact(("heel", "toe"), 0.9, landing=landing),
        phases=(Phase("flight", FLIGHT), Phase("stance", STANCE, ("heel", "toe"))),
    )
    return problem, SolveOptions(partitions=partitions)


@pytest.fixture(scope="module")
def drop():
    problem, options = _drop()
    return stc_mj.solve(problem, options)


def _mass_and_jacobian(m: mujoco.MjModel, q: np.ndarray, sites) -> tuple[np.ndarray, np.ndarray]:
    d = mujoco.MjData(m)
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    mass = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, mass)
    rows = []
    for s in sites:
        jac = np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jac, None, m.site(s).id)
        rows += [jac[0], jac[2]]
    return mass, np.array(rows)


def test_a_flat_drop_lands_with_the_closed_form_inelastic_impact(drop):
    """Converged. In the flight the centre of mass falls freely whatever the motors do: its
    velocity before the impact is (0, -g t) to 1e-4 m/s (the scheme's error over the flight's
    10 intervals). The post-impact velocity is the unique inelastic one, v+ = v- - M^-1 J^T
    (J M^-1 J^T)^+ J v-, from MuJoCo's own mass matrix (mj_fullM) and site Jacobians
    (mj_jacSite), not from the inverse dynamics the NLP uses, to 1e-6 of |v-| (IPOPT's
    tolerance); J^T Lambda is M (v+ - v-) the same way, the impulse pushes up, and the total
    impulse is the change of the momentum M (v_com+ - v_com-) to 1e-6 relative (MuJoCo's
    centre-of-mass velocities)."""
    assert drop.status is stc_mj.Status.CONVERGED, drop.message
    tr = drop.trajectory
    assert tr.impact_index is not None and tr.impulse is not None
    assert tr.qvel_pre_impact is not None
    (k,) = tr.impact_index
    assert tr.t[k] == pytest.approx(FLIGHT, abs=1e-12)
    v_pre, v_post = tr.qvel_pre_impact[0], tr.qvel[k]
    m = drop.model.mj
    mass, jac = _mass_and_jacobian(m, tr.qpos[k], ("heel", "toe"))
    inv = np.linalg.inv(mass)
    expected = v_pre - inv @ jac.T @ np.linalg.pinv(jac @ inv @ jac.T) @ (jac @ v_pre)
    assert np.abs(v_post - expected).max() <= 1e-6 * np.abs(v_pre).max()
    impulse = tr.impulse[0]  # (sites, 3) N.s
    jt_lambda = jac.T @ impulse[:, [0, 2]].ravel()
    assert np.abs(jt_lambda - mass @ (v_post - v_pre)).max() <= 1e-6 * np.abs(jt_lambda).max()
    assert impulse[:, 2].min() >= -1e-9 and impulse[:, 2].sum() > 0
    d = mujoco.MjData(m)

    def momentum(v: np.ndarray) -> np.ndarray:
        d.qpos[:], d.qvel[:] = tr.qpos[k], v
        mujoco.mj_forward(m, d)
        mujoco.mj_subtreeVel(m, d)
        return float(m.body_subtreemass[0]) * d.subtree_linvel[0]

    total = float(m.body_subtreemass[0])
    assert np.abs(momentum(v_pre) / total - [0.0, 0.0, -G * FLIGHT]).max() < 1e-4
    change = momentum(v_post) - momentum(v_pre)
    assert np.abs(impulse.sum(axis=0) - change).max() <= 1e-6 * np.abs(change).max()


def test_the_trapezoidal_rule_lands_with_the_same_closed_form():
    """The impact does not depend on the scheme: with the trapezoidal rule too the post-impact
    velocity is the closed-form inelastic one from MuJoCo's M and J, to 1e-6 of |v-|."""
    problem, options = _drop()
    sol = stc_mj.solve(problem, dataclasses.replace(options, transcription="trapezoidal"))
    assert sol.status is stc_mj.Status.CONVERGED, sol.message
    tr = sol.trajectory
    assert tr.impact_index is not None and tr.qvel_pre_impact is not None
    (k,) = tr.impact_index
    mass, jac = _mass_and_jacobian(sol.model.mj, tr.qpos[k], ("heel", "toe"))
    inv = np.linalg.inv(mass)
    v_pre = tr.qvel_pre_impact[0]
    expected = v_pre - inv @ jac.T @ np.linalg.pinv(jac @ inv @ jac.T) @ (jac @ v_pre)
    assert np.abs(tr.qvel[k] - expected).max() <= 1e-6 * np.abs(v_pre).max()


def test_the_flights_last_interval_integrates_the_pre_impact_state(drop):
    """Sampled between points, the interval that ends at the impact is the scheme's cubic
    through (q, v-) at its end: just before the impact the sampled velocity is v- (to the
    cubic's slope over 1 us), just after it v+, and the position is continuous."""
    tr, lay = drop.trajectory, drop.layout
    assert tr.impact_index is not None and tr.qvel_pre_impact is not None
    (k,) = tr.impact_index
    tc = float(tr.t[k])
    scheme = get_transcription(drop.options.transcription)
    q, v, _ = scheme.sample(lay, tr.points(), np.array([tc - 1e-6, tc, tc + 1e-6]))
    assert np.abs(v[0] - tr.qvel_pre_impact[0]).max() < 1e-4
    assert np.abs(v[2] - tr.qvel[k]).max() < 1e-4
    assert np.abs(q[0] - q[1]).max() < 1e-5 and np.abs(q[2] - q[1]).max() < 1e-5


def test_the_symbolic_witness_agrees_on_the_impact_rows():
    """The impact's rows (pre-impact dynamics, impulse-momentum) of the symbolic backend (its own
    Lagrangian and planar geometry) agree with the MuJoCo backend's to 1e-8 relative at random
    points of a builder lamp landing on heel and toe."""
    fig = Figure(
        lengths=(0.3, 0.5, 0.5, 0.2),
        radii=(0.025, 0.02, 0.02, 0.05),
        densities=(2700.0, 2700.0, 2700.0, 1000.0),
        feet=True,
    )
    model = stc_mj.load_model(build_xml(fig))
    crouch = (0.0, 0.026, 0.0, 2.007, -1.047, 1.396)
    problem = Problem(
        model=model,
        duration=0.4,
        initial_qpos=crouch,
        final_qpos=crouch,
        name="lamp_hop",
        objective="effort",
        contact=Contact(("heel", "toe"), 0.9, landing="impact"),
        ctrl_lower=(0.0,) * 3,
        ctrl_upper=(1000.0,) * 3,
        phases=(
            Phase("stance", 0.1, ("heel", "toe")),
            Phase("flight", 0.1),
            Phase("stance", 0.2, ("heel", "toe")),
        ),
    )
    nlps = [
        build_nlp(problem, SolveOptions(partitions=8, backend=b)) for b in ("mujoco", "symbolic")
    ]
    rows = np.array([b in ("pre-impact dynamics", "impulse") for b in nlps[0].blocks])
    assert rows.sum() == 2 * model.mj.nv
    evals = [ca.Function("g", [n.w], [n.g]) for n in nlps]
    rng = np.random.default_rng(14)
    for _ in range(10):
        w = nlps[0].x0 + rng.normal(0, 0.3, nlps[0].x0.size)
        a, b = (np.array(e(w)).ravel()[rows] for e in evals)
        assert np.abs(a - b).max() <= 1e-8 * max(np.abs(a).max(), 1.0)
    for n in nlps:
        n.release()


def test_the_trackers_model_follows_the_plans_contacts(drop):
    """The judge's tracker (contact_replay.scheduled) models a physics step with MuJoCo's
    contacts on in the plan's stances and in a touch joined to one without a break, and off in
    the rest of a flight; the step that crosses the landing's impact is named (its reference
    velocity jumps by the plan's v+ - v-, which the floor delivers, not the feedforward)."""
    p = drop.problem
    m, _ = contact_model(drop.model, drop.h, p.contact.sites, p.contact.floor)
    ref, offset = contact_reference(drop, m)
    assert offset == 0.0  # the drop starts in the air: nothing lowered
    tr = drop.trajectory
    (node,) = tr.impact_index
    (k,) = ref.impact_steps
    assert ref.t[k + 1] == pytest.approx(tr.t[node], abs=1e-12)
    # the sampled jump against the plan's: the pre-impact sample is one physics step early,
    # so it differs from v- by about a- dt (twice that allowed: a- varies over the step)
    jump = ref.qvel[k + 1] - ref.qvel[k]
    planned = tr.qvel[node] - tr.qvel_pre_impact[0]
    dt = ref.timestep
    assert np.abs(jump - planned).max() <= 2 * np.abs(tr.qacc_pre_impact[0]).max() * dt
    assert np.abs(planned).max() > 1.0  # the fall's 1.96 m/s: a jump worth naming
    on = scheduled(m, ref)
    t = ref.t[:-1]
    assert not on[t < FLIGHT - 0.01].any()  # the fall: feet 2 cm and more above the floor
    assert on[t >= FLIGHT - 1e-9].all()  # the stance (every step carries the weight)
    # a reference brushed 50 um into the floor in mid-flight stays off; touching the floor in
    # the last two steps before the landing, joined to the stance, is on
    d = mujoco.MjData(m)
    heel = m.site("heel").id

    def into_floor(q: np.ndarray) -> np.ndarray:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        out = q.copy()
        out[1] -= d.site_xpos[heel, 2] + 50e-6  # base_z: heel and toe (flat) 50 um deep
        return out

    q = ref.qpos.copy()
    brushed = np.flatnonzero(np.abs(ref.t - 0.1) < 2.5 * dt)
    for j in [*brushed, k - 1, k]:
        q[j] = into_floor(q[j])
    on2 = scheduled(m, dataclasses.replace(ref, qpos=q))
    assert not on2[brushed].any()
    assert on2[[k - 1, k]].all()
    assert (on2 == on)[np.setdiff1d(np.arange(len(on)), [k - 1, k])].all()
    with pytest.raises(ValueError, match=r"impact_steps \(.*\) must be in 0 \.\. "):
        dataclasses.replace(ref, impact_steps=(len(ref.ctrl),))


def test_the_force_figure_keeps_the_impact_off_its_scale_and_writes_its_impulses(drop):
    """contact_force.png of the drop: the landing's impulse drawn as a force is a spike of
    Lambda / dt (the plan's, thousands of newtons) that would flatten the stance; the axes are
    scaled to the forces outside the impact's window, and the impulses, the plan's and
    MuJoCo's, are written at the impact in N.s, as validation.json has them."""
    from stc_mj.validation.plots import contact_force_figure

    v = stc_mj.validate(drop)
    j = v.contact
    assert j is not None
    (imp,) = j.impacts
    fig = contact_force_figure(j, str(v.verdict))
    lo, hi = imp["window_s"]
    outside = (j.reference.t < lo) | (j.reference.t > hi)
    for i, (ax, site) in enumerate(zip(fig.axes, j.reference.sites, strict=True)):
        spike = float(j.reference.contact_force[:, i, 2].max())
        stance = float(j.reference.contact_force[outside, i, 2].max())
        top = ax.get_ylim()[1]
        assert stance < top < 0.5 * spike, (stance, top, spike)
        plan, got = imp["planned_Ns"][site], imp["replayed_Ns"][site]
        (text,) = [t.get_text() for t in ax.texts if "impact" in t.get_text()]
        assert f"plan ({plan[0]:.2f}, {plan[2]:.2f}) N.s" in text, text
        assert f"MuJoCo ({got[0]:.2f}, {got[2]:.2f}) N.s" in text, text


def test_the_run_folder_keeps_the_impacts(drop, tmp_path):
    """save_run / load_run keep the impact arrays exactly; the sampling after loading is the
    same."""
    stc_mj.save_run(drop, tmp_path / "run")
    back = stc_mj.load_run(tmp_path / "run")
    a, b = drop.trajectory, back.trajectory
    for name in ("impact_index", "qvel_pre_impact", "qacc_pre_impact", "impulse"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert b.impact_index is not None and b.impact_index.dtype.kind == "i"


def test_landing_and_rollout_fields_are_checked_with_one_line_errors(tmp_path):
    with pytest.raises(ValueError, match="contact.landing must be one of at_rest, impact"):
        Contact(("heel",), landing="bounce")
    with pytest.raises(ValueError, match=r"contact.impact_cost must be in \[0, 1e6\]"):
        Contact(("heel",), landing="impact", impact_cost=-1.0)
    with pytest.raises(ValueError, match='impact_cost needs landing = "impact"'):
        Contact(("heel",), impact_cost=1.0)
    with pytest.raises(ValueError, match="guess 'rollout' needs a control schedule"):
        SolveOptions(guess="rollout")
    with pytest.raises(ValueError, match="row 2: t = 0 s must be after"):
        SolveOptions(guess="rollout", rollout_ctrl=((0.0, 1.0), (0.0, 2.0)))
    with pytest.raises(ValueError, match="needs guess 'rollout'"):
        SolveOptions(rollout_ctrl=((0.0, 1.0),))
    problem, options = _drop()
    wrong = SolveOptions(partitions=30, guess="rollout", rollout_ctrl=((0.0, 1.0, 1.0),))
    with pytest.raises(ValueError, match="rows have 2 controls; the model has 3 actuators"):
        stc_mj.solve(problem, wrong)
    text = (ROOT / "examples" / "hopper_hop.toml").read_text()
    text = text.replace("models/hopper.xml", str(HOPPER))
    for bad, words in (
        (text.replace("friction = 0.9", 'friction = 0.9\nlanding = "soft"'), "contact.landing"),
        (text + '\n[rollout]\nctrl = [[0.0, "a", 0.0, 0.0]]\n', r"rollout.ctrl\[1\]\[2\]"),
        (text + '\nguess = "linear"\n[rollout]\nctrl = [[0.0, 0.0, 0.0, 0.0]]\n', "guess"),
    ):
        path = tmp_path / "bad.toml"
        path.write_text(bad)
        with pytest.raises(ValueError, match=words) as err:
            stc_mj.load_scenario(path)
        assert "\n" not in str(err.value)


def test_a_rollout_guess_is_mujocos_simulation_of_the_schedule():
    """guess "rollout": the starting points are MuJoCo's own simulation of the schedule (the
    judge's contact model, contacts on): the hopper dropped with its motors off falls as MuJoCo
    drops it, z(t) = z0 - g t^2 / 2 before it touches (0.1 s: still 0.147 m up), to 1e-9 m:
    the hopper's RK4 is exact on a parabola and the points fall on its 2 ms steps."""
    problem, _ = _drop()
    options = SolveOptions(partitions=30, guess="rollout", rollout_ctrl=((0.0, 0.0, 0.0, 0.0),))
    nlp = build_nlp(problem, options)
    pts = initial_guess(problem, options, nlp.layout.t)
    early = nlp.layout.t <= 0.1
    t = nlp.layout.t[early]
    fall = problem.initial_qpos[1] - 0.5 * G * t**2
    assert np.abs(pts.q[1, early] - fall).max() < 1e-9
    assert np.abs(pts.ctrl).max() == 0.0
    nlp.release()


@pytest.fixture(scope="module")
def springs_hop():
    """examples/luxo_springs_hop.toml solved (its rollout guess) and judged once."""
    scenario = stc_mj.load_scenario(ROOT / "examples" / "luxo_springs_hop.toml")
    sol = stc_mj.solve(scenario)
    return sol, stc_mj.validate(sol)


@pytest.mark.slow
def test_springs_only_luxo_hop_lands_as_mujoco_lands_it(springs_hop):
    """The builder Luxo lamp hops 0.125 m from rest to rest on its springs alone, landing with
    an impact. Converged; its flight keeps its momentum to 2% of M v (measured 1.5%, the
    verdict allows 5%; integrated to v+ instead of v- the flight would "drift" by the impulse,
    about 60%);
    in MuJoCo's stabilised replay with contacts on every take-off and landing is within one mesh
    step of the plan's, the lamp within 1 cm and 1 deg (the verdict's limits; measured 2.7 mm,
    0.40 deg in the lamp's absolute angles, and 0.58 deg in a joint angle, also within), the
    feet within 2 mm of penetration and slip, the floor force within 10% of the weight, and
    MuJoCo's floor impulse over the landing window within 10% of the planned one at the toe,
    which takes most of it (the contact model stops the feet as the plan's impulse does;
    measured 3.4%, with MuJoCo's impulses as its RK4 applied them: its first-stage forces x
    timestep made it 15%);
    the replay at half the physics step within 0.1 of the limits of it (measured 0.049: with
    the tracker's model contacts on in the flight, where the heel brushes the floor just after
    its take-off, 0.18, and the joints turned 1.04 deg off). The verdict: realisable."""
    sol, v = springs_hop
    assert sol.status is stc_mj.Status.CONVERGED, sol.message
    c = v.contact
    assert c is not None
    (flight,) = c.flights
    drift = max(flight["momentum_x_Ns"], flight["momentum_z_plus_Mgt_Ns"])
    assert drift < 0.02 * flight["momentum_scale_Ns"]
    report = c.report
    step = sol.h
    for site in report.sites:
        for planned, replayed in (
            (site.planned_takeoff_s, site.takeoff_s),
            (site.planned_landing_s, site.landing_s),
        ):
            assert len(planned) == len(replayed) == 1, site
            assert abs(planned[0] - replayed[0]) <= step, site
        assert site.max_penetration_m <= 0.002 and site.max_slip_m <= 0.002, site
    assert report.interval_force_rms_of_weight <= 0.1
    assert v.max_base_deviation_m <= 0.01 and v.max_angle_deviation_deg <= 1.0
    assert c.stabilised.max_position_m <= 0.01 and c.stabilised.max_angle_deg <= 1.0
    assert c.step_check is not None and c.step_check["share_of_limits"] <= 0.1
    assert v.verdict is stc_mj.Verdict.REALISABLE, v.reasons
    (impact,) = c.impacts
    planned = np.array(impact["planned_Ns"]["toe"])
    replayed = np.array(impact["replayed_Ns"]["toe"])
    assert np.linalg.norm(replayed - planned) <= 0.1 * np.linalg.norm(planned)


@pytest.mark.slow
def test_an_impact_cost_softens_the_hoppers_landing_until_mujoco_holds_it():
    """examples/hopper_hop_impact.toml: the hop landing with an impact, impact_cost 1. The cost
    cuts the heel's impulse from 21.8 N.s (cost 0, README) to below 5 N.s (measured 2.5), and
    MuJoCo's stabilised replay with contacts on judges it realisable: the landings within one
    mesh step (measured 3.5 / 4.8 ms; the hop landing at rest is 23 / 19 ms late), within 2 cm
    and 3 deg (issue 14's hop targets; measured 1.8 mm and 0.17 deg)."""
    scenario = stc_mj.load_scenario(ROOT / "examples" / "hopper_hop_impact.toml")
    sol = stc_mj.solve(scenario)
    assert sol.status is stc_mj.Status.CONVERGED, sol.message
    (row,) = sol.impact_table()
    assert np.hypot(*np.array(row["impulse_Ns"]["heel"])[[0, 2]]) < 5.0
    v = stc_mj.validate(sol)
    assert v.verdict is stc_mj.Verdict.REALISABLE, v.reasons
    c = v.contact
    assert c is not None
    for site in c.report.sites:
        assert abs(site.landing_s[0] - site.planned_landing_s[0]) <= sol.h, site
    assert c.stabilised.max_position_m <= 0.02 and c.stabilised.max_angle_deg <= 3.0
