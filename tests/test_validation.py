"""Realisability: replay against forward simulation, orders, invariants, verdicts."""

from __future__ import annotations

import dataclasses
import json

import mujoco
import numpy as np
import pytest
from conftest import slow_after, solved

from stc_mj import Problem, Scenario, SolveOptions, load_model, solve
from stc_mj.cli import main
from stc_mj.testing import assert_paths_close, assert_realisable
from stc_mj.thesis.tables import table_names, table_solution
from stc_mj.units import thesis_to_qpos
from stc_mj.validation import Thresholds, unpowered_problem, validate
from stc_mj.validation.replay import (
    initial_state,
    interval_replay,
    physics_timestep,
    position_angle,
    replay_model,
    schedule,
    simulate,
    simulate_naive,
    simulate_schedule,
    spring_omega,
    worst_pose_omega,
)

POWER_EXAMPLES = [f"MPA{p}{c}" for p in (1, 2, 3) for c in "abc"]


@pytest.mark.parametrize("name", slow_after(POWER_EXAMPLES, keep=2))
def test_default_mode_power_examples_are_realisable(name):
    sol = solved(name, "hermite_simpson", "mujoco")
    assert sol.status == "converged", sol.message
    v = assert_realisable(sol)
    # The default thresholds are 1 cm / 1 deg; resolved Hermite-Simpson solutions reach ~1 mm /
    # 0.5 deg (measured here: at most 0.2 mm / 0.3 deg at 8 partitions), per coordinate of the
    # plan against its replay (a miss names the coordinate and the time).
    assert_paths_close(sol, v, position_m=1e-3, angle_deg=0.5)


@pytest.mark.slow
def test_thesis_mode_mpa1c_is_rejected_with_unresolved_springs():
    # Symbolic backend: in thesis mode IPOPT's path is sensitive to round-off in the objective's
    # expression graph; with the MuJoCo backend the same optimum (objective 11.198) ends in
    # Error_In_Step_Computation (measured), which would test IPOPT, not the verdict.
    sol = solved("MPA1c", "thesis_fd", "symbolic", mode="thesis")
    assert sol.status == "converged"  # the optimiser is satisfied ...
    v = validate(sol)
    assert v.verdict == "not_realisable"  # ... the physics is not
    assert any("unresolved on intervals" in r for r in v.reasons), v.reasons
    assert v.resolution.omega_h.max() > 10
    # In Hermite-Simpson the stiff schedule's quadratic interpolant dips below 0 between points:
    # negative springs, an unstable replay.
    hs = validate(solved("MPA1c", "hermite_simpson", "symbolic", mode="thesis"))
    assert hs.verdict in ("diverged", "not_realisable")
    assert any("below its lower bound" in r for r in hs.reasons)


def _constant_stiffness_flight(model, k, duration):
    q0 = thesis_to_qpos([0.0, 0.5, 80.0, 70.0, 50.0])
    v0 = np.array([1.0, 3.0, 0.5, -2.0, 3.0])
    d = mujoco.MjData(model)
    d.qpos[:], d.qvel[:], d.ctrl[:] = q0, v0, k
    for _ in range(round(duration / model.opt.timestep)):
        mujoco.mj_step(model, d)
    return q0, d.qpos.copy()


@pytest.mark.parametrize(
    ("transcription", "order"), slow_after([("trapezoidal", 2), ("hermite_simpson", 4)])
)
def test_replay_error_falls_at_the_transcription_order(model, transcription, order):
    """Stiffness held at a known constant; end poses from a MuJoCo flight with it."""
    k, duration = (0.4, 0.03), 1.0
    q0, q1 = _constant_stiffness_flight(model, k, duration)
    errors = []
    for n in (16, 32, 64):
        p = Scenario(
            Problem(
                duration=duration,
                initial_qpos=tuple(q0),
                final_qpos=tuple(q1),
                ctrl_lower=k,
                ctrl_upper=tuple(x + 1e-9 for x in k),
                floor=False,
            ),
            SolveOptions(
                partitions=n, ctrl_guess=k, transcription=transcription, backend="symbolic"
            ),
        )
        sol = solve(p)
        assert sol.status == "converged"
        v = validate(sol)
        errors.append(max(v.max_base_deviation_m / 0.01, v.max_angle_deviation_deg / 1.0))
    measured = np.log2(errors[0] / errors[-1]) / 2
    # Measured 1.83 (trapezoidal) and 3.85 (Hermite-Simpson) over 16 -> 64; asymptotic 2 and 4.
    assert measured > order - 0.5, (errors, measured)


def test_passive_flight_keeps_its_momenta(model):
    base = solved("MPA1b", "hermite_simpson", "symbolic")
    sol = solve(unpowered_problem(base.problem, base.options))
    assert sol.status == "converged"
    v = validate(sol)
    assert v.verdict == "realisable"
    # Along MuJoCo's own RK4 simulation of the passive flight: rounding only (measured 1e-14).
    for name, drift in v.replay_invariants.drift.items():
        assert drift < 1e-10, name
    # Along the optimised trajectory: the collocation equations hold to IPOPT's tolerance, and
    # momentum is a smooth function of them (measured ~1e-7 N.s).
    for name, drift in v.invariants.drift.items():
        assert drift < 1e-5, name


def test_fast_replay_equals_naive_loop_bit_for_bit():
    sol = solved("MPA1c", "hermite_simpson", "mujoco")
    m0 = load_model().mj
    sch = schedule(sol, m0)
    m = replay_model(sol, sch)
    s0 = initial_state(m, sol.trajectory.qpos[0], sol.trajectory.qvel[0])
    fast = simulate(m, s0[None], sch.ctrl[None])[0]
    assert np.array_equal(fast, simulate_naive(m, s0, sch.ctrl))


def test_each_interval_takes_its_own_physics_step():
    """The thesis's MTC2c table has springs of 10^2 to 10^4 N.m/rad from interval to interval:
    each interval's step is set by its own stiffest spring (at the pose of the smallest
    effective inertia), and the chained rollouts equal a plain mj_step loop that sets the
    timestep at every step, bit for bit."""
    sol = table_solution("MTC2c")
    m0 = load_model().mj
    sch = schedule(sol, m0)
    ring = np.fmax(spring_omega(m0, sol.trajectory.qpos, sol.trajectory.ctrl),
                   worst_pose_omega(sol, m0))  # fmt: skip
    nodes = np.flatnonzero(sol.trajectory.is_node)
    for k, (a, b) in enumerate(zip(nodes[:-1], nodes[1:], strict=True)):
        expect = physics_timestep(sol.h, m0.opt.timestep, None, float(ring[a : b + 1].max()))
        assert sch.steps[k] == expect, k
    assert sch.steps.min() >= round(sol.h / 2**-10)  # never above the lamp's own step
    assert sch.steps.max() > 20 * sch.steps.min()  # measured 9026 vs 239 steps per interval
    # One step for the whole motion (the stiffest interval's) would take 4x the steps.
    assert len(sch.steps) * sch.steps.max() > 3 * sch.steps.sum()
    assert np.allclose(np.diff(sch.t), sch.dt, rtol=1e-9, atol=0)
    m = replay_model(sol, sch)
    s0 = initial_state(m, sol.trajectory.qpos[0], sol.trajectory.qvel[0])
    fast = simulate_schedule(m, s0, sch)
    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, s0, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    naive = [s0.copy()]
    for u, dt in zip(sch.ctrl, sch.dt, strict=True):
        m.opt.timestep = dt
        d.ctrl[:] = u
        mujoco.mj_step(m, d)
        buf = np.empty_like(s0)
        mujoco.mj_getState(m, d, buf, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        naive.append(buf)
    assert np.array_equal(fast, np.array(naive))


def test_per_interval_steps_leave_the_interval_errors_as_they_were():
    """The verdict's local errors (one interval simulated from the plan's node) do not depend
    on which step the interval takes: MPA2c's thesis table, springs up to omega h = 883,
    replayed per interval at each interval's own step and at the stiffest interval's step
    throughout. They agree to 1e-3 of the largest local error (measured 7e-5: 3e-3 deg of 44
    deg); the whole-motion replays of these tables are chaotic (thousands of degrees off) and
    not compared."""
    sol = table_solution("MPA2c")
    m0 = load_model().mj
    sch, even = schedule(sol, m0), schedule(sol, m0, uniform=True)
    assert len(np.unique(sch.steps)) > 1 and len(np.unique(even.steps)) == 1
    assert sch.steps.sum() < 0.8 * even.steps.sum()
    a, b = interval_replay(sol, sch=sch), interval_replay(sol, sch=even)
    coords = sol.model.coordinates
    base, angle = position_angle(coords, a.error - b.error)
    assert np.nanmax(base) < 1e-3 * np.nanmax(b.base_m), np.nanmax(base)
    assert np.nanmax(angle) < 1e-3 * np.nanmax(b.angle_deg), np.nanmax(angle)


@pytest.mark.parametrize("bad", [np.nan, -1e7])
def test_nan_or_exploding_schedule_is_diverged(bad):
    sol = solved("MPA1a", "trapezoidal", "mujoco")
    ctrl = sol.trajectory.ctrl.copy()
    ctrl[3, 1] = bad
    broken = dataclasses.replace(sol, trajectory=dataclasses.replace(sol.trajectory, ctrl=ctrl))
    v = validate(broken)
    assert v.verdict == "diverged"
    assert "diverged" in v.reasons[0]
    json.dumps(v.to_dict(), allow_nan=False)  # no NaN leaks into the report


def test_control_interval_must_be_whole_physics_steps():
    with pytest.raises(ValueError, match="whole number of physics steps"):
        physics_timestep(0.25, 0.001, requested=0.0011)
    assert physics_timestep(0.25, 0.001, requested=0.25 / 200) == 200
    # Default: at most the model's step, and at most 0.2 / omega so the spring is resolved.
    assert physics_timestep(0.25, 2**-10) == 256
    assert physics_timestep(0.25, 2**-10, omega_max=1000.0) == 1250


def test_spring_frequency_uses_mujoco_inertia(model):
    """omega = sqrt(k / I_eff) with I_eff = 1/(M^-1)_jj; compare with the dense inverse."""
    q = np.array([0.1, 0.2, 1.0, 0.3, -0.4])
    d = mujoco.MjData(model)
    d.qpos[:] = q
    mujoco.mj_forward(model, d)
    full = np.zeros((5, 5))
    mujoco.mj_fullM(model, d, full)
    inv = np.linalg.inv(full)
    w = spring_omega(model, q[None], np.array([[50.0, 2.0]]))[0]
    assert w == pytest.approx(np.sqrt(np.array([50.0, 2.0]) * inv[[3, 4], [3, 4]]), rel=1e-12)


@pytest.mark.slow
def test_no_published_thesis_table_is_realisable():
    """Every one of the thesis's 26 tables fails replay (its own finite differences leave a
    residual of 1-150 N.m, mostly on the unactuated base: the centre of mass does not fall
    freely)."""
    names = table_names()
    assert len(names) == 26
    verdicts = {}
    for n in names:
        sol = table_solution(n)
        assert sol.max_dynamics_residual > 0.5, n
        verdicts[n] = validate(sol).verdict
    assert "realisable" not in verdicts.values(), verdicts


def test_missing_table_cell_is_filled_and_said():
    sol = table_solution("MPA3c")
    assert np.isfinite(sol.trajectory.ctrl).all()
    assert "k2 missing in the source at t = 0.625 s" in sol.message


def test_validate_cli_writes_report(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["solve", "--example", "MPA1a", "--out", str(run), "--no-validate"]) == 0
    before = (run / "solution.npz").read_bytes()
    assert not (run / "validation.json").exists()
    assert main(["validate", str(run)]) == 0
    report = json.loads((run / "validation.json").read_text())
    for key in (
        "verdict",
        "max_base_deviation_m",
        "max_angle_deviation_deg",
        "max_interval_error",
        "invariant_drift",
        "unpowered_reference",
        "reasons",
    ):
        assert key in report
    assert report["verdict"] == "realisable"
    assert report["unpowered_reference"]["verdict"] == "realisable"
    with np.load(run / "replay.npz") as z:
        assert z["deviation"].shape == z["planned"].shape == z["simulated"].shape
    assert (run / "solution.npz").read_bytes() == before
    for png in ("replay.png", "stiffness.png", "deviation.png"):
        assert (run / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_validate_thesis_table_cli(tmp_path, capsys):
    out = tmp_path / "t"
    code = main(["validate", "--thesis-table", "MPA1a", "--out", str(out), "--no-reference"])
    assert code == 6
    summary = json.loads((out / "summary.json").read_text())
    assert summary["verdict"] == "not_realisable"
    assert "not_realisable" in capsys.readouterr().out


@pytest.mark.parametrize("wild", ["thesis table", "nan control"])
def test_feedback_on_a_wild_plan_reports_loss_and_logs_nothing(tmp_path, monkeypatch, wild):
    """Tracking a stiff, locally inconsistent plan (the thesis's MPA1a table) or one with a NaN
    control must end as 'not even with feedback', MuJoCo's warnings collected, never written to
    MUJOCO_LOG.TXT in the working folder (a NaN control made MuJoCo warn while linearising)."""
    from stc_mj.model import load_model
    from stc_mj.validation.feedback import track
    from stc_mj.validation.replay import schedule

    monkeypatch.chdir(tmp_path)
    if wild == "thesis table":
        sol = table_solution("MPA1a")
    else:
        sol = solved("MPA1a", "trapezoidal", "mujoco")
        ctrl = sol.trajectory.ctrl.copy()
        ctrl[0, 1] = np.nan
        sol = dataclasses.replace(sol, trajectory=dataclasses.replace(sol.trajectory, ctrl=ctrl))
    fb = track(sol, schedule(sol, load_model().mj), Thresholds())
    assert not fb.tracked
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
