"""The solve pipeline: known answers, constraints at the solution, honest statuses, run folders."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import solved

from stc_mj import Problem, Scenario, SolveOptions, load_run, save_run, solve
from stc_mj.nlp import classify
from stc_mj.units import thesis_to_qpos

TRANSCRIPTIONS = ("trapezoidal", "hermite_simpson", "thesis_fd")
BACKENDS = ("symbolic", "mujoco")

REPO = Path(__file__).resolve().parent.parent


def simulate_unpowered(model, q0, v0, duration):
    """MuJoCo forward simulation with zero stiffness; returns qpos at every physics step."""
    d = mujoco.MjData(model)
    d.qpos[:], d.qvel[:] = q0, v0
    steps = round(duration / model.opt.timestep)
    assert steps * model.opt.timestep == pytest.approx(duration, abs=1e-12)
    out = [d.qpos.copy()]
    for _ in range(steps):
        mujoco.mj_step(model, d)
        out.append(d.qpos.copy())
    return np.array(out)


@pytest.mark.parametrize("transcription", ["trapezoidal", "hermite_simpson"])
@pytest.mark.parametrize("backend", BACKENDS)
def test_zero_stiffness_motion_is_the_free_flight(model, transcription, backend):
    """With stiffness held at ~0 and both end poses taken from a MuJoCo flight, the solved motion
    must be that flight (a two-point boundary value problem of the free chain)."""
    duration = 0.625  # 640 physics steps of 2^-10 s
    q0 = thesis_to_qpos([0.0, 0.4, 80.0, 70.0, 50.0])
    v0 = np.array([1.0, 2.5, 0.8, -1.5, 2.0])
    flight = simulate_unpowered(model, q0, v0, duration)
    problem = Scenario(
        Problem(
            duration=duration,
            initial_qpos=tuple(q0),
            final_qpos=tuple(flight[-1]),
            ctrl_lower=(0.0, 0.0),
            ctrl_upper=(1e-9, 1e-9),
            floor=False,
        ),
        SolveOptions(
            partitions=20, ctrl_guess=(0.0, 0.0), transcription=transcription, backend=backend
        ),
    )
    sol = solve(problem)
    assert sol.status == "converged", sol.message
    tr = sol.trajectory
    steps = np.round(tr.t / model.opt.timestep).astype(int)
    err = np.abs(tr.qpos - flight[steps]).max()
    # Local error O(h^3) trapezoidal / O(h^5) Hermite-Simpson at h = 0.031 s, amplified by
    # the boundary value problem; measured 2.4e-3 / 2.0e-6 (m or rad). Bounds with ~2.5x margin.
    bound = {"trapezoidal": 6e-3, "hermite_simpson": 5e-6}[transcription]
    assert err < bound
    assert tr.qvel[0] == pytest.approx(v0, abs=50 * bound)  # the take-off speed was recovered


@pytest.mark.parametrize("transcription", TRANSCRIPTIONS)
@pytest.mark.parametrize("backend", BACKENDS)
def test_mpa1a_converges_and_satisfies_its_constraints(model, transcription, backend):
    sol = solved("MPA1a", transcription, backend)
    assert sol.status == "converged", sol.message
    p, tr = sol.problem, sol.trajectory
    # IPOPT's constraint tolerance is 1e-6 in each constraint's own units.
    assert tr.qpos[0] == pytest.approx(p.initial_qpos, abs=1e-6)
    assert tr.qpos[-1] == pytest.approx(p.final_qpos, abs=1e-6)
    d = mujoco.MjData(model)
    for q in tr.qpos:
        d.qpos[:] = q
        mujoco.mj_kinematics(model, d)
        assert d.site_xpos[:, 2].min() > -1e-6  # floor
    assert tr.ctrl.min() > -1e-6 and tr.ctrl.max() < 1000 + 1e-6


@pytest.mark.parametrize("transcription", TRANSCRIPTIONS)
def test_saved_arrays_obey_mujoco_inverse_dynamics(model, tmp_path, transcription):
    """Recompute qfrc_inverse - qfrc_actuator with plain MuJoCo from solution.npz at the points
    the summary says the dynamics are enforced."""
    sol = solved("MPA1b", transcription, "mujoco")
    save_run(sol, tmp_path / "run")
    with np.load(tmp_path / "run" / "solution.npz") as z:
        qpos, qvel, qacc, ctrl, dyn = (
            z[k] for k in ("qpos", "qvel", "qacc", "ctrl", "dynamics_enforced")
        )
    d = mujoco.MjData(model)
    worst = 0.0
    for i in np.flatnonzero(dyn):
        d.qpos[:], d.qvel[:], d.qacc[:], d.ctrl[:] = qpos[i], qvel[i], qacc[i], ctrl[i]
        mujoco.mj_inverse(model, d)
        f = d.qfrc_inverse.copy()
        mujoco.mj_fwdActuation(model, d)
        worst = max(worst, np.abs(f - d.qfrc_actuator).max())
    # IPOPT's constraint tolerance: 1e-6 N.m (gravity torques are ~3 N.m).
    assert worst < 1e-6
    assert worst == pytest.approx(sol.max_dynamics_residual, rel=1e-6, abs=1e-12)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    expected = {
        "trapezoidal": "all points",
        "thesis_fd": "interior nodes (not the first and last)",
        "hermite_simpson": "all points (nodes and interval midpoints)",
    }[transcription]
    assert summary["dynamics_points"] == expected


def test_symbolic_solution_obeys_mujoco_dynamics(model):
    """The symbolic backend's answer, checked by MuJoCo's inverse dynamics (the two backends'
    optima differ: the near-zero power objective has many near-optimal motions)."""
    from stc_mj.dynamics.inverse import residuals

    tr = solved("MPA1b", "hermite_simpson", "symbolic").trajectory
    z = np.hstack([tr.qpos, tr.qvel, tr.qacc, tr.ctrl]).T
    # IPOPT's 1e-6 N.m tolerance plus the two derivations' 1e-10 relative disagreement.
    assert np.abs(residuals(model, mujoco.MjData(model), z)).max() < 1.1e-6


def test_run_folder_round_trip(tmp_path):
    sol = solved("MPA1a", "hermite_simpson", "mujoco")
    save_run(sol, tmp_path / "r")
    back = load_run(tmp_path / "r")
    for k in ("t", "qpos", "qvel", "qacc", "ctrl", "is_node", "dynamics_enforced"):
        assert np.array_equal(getattr(back.trajectory, k), getattr(sol.trajectory, k))
    assert back.problem == sol.problem
    assert back.summary() == sol.summary()
    table = (tmp_path / "r" / "table.csv").read_text().splitlines()
    assert table[0] == "t_s,x0_m,y0_m,q1_deg,q2_deg,q3_deg,k1_Nm_per_rad,k2_Nm_per_rad"
    assert len(table) == 1 + 9
    first = [float(x) for x in table[1].split(",")]
    assert first[:6] == pytest.approx([0, 0, 0, 90, 60, 45], abs=1e-6)


def test_existing_result_is_not_overwritten(tmp_path):
    sol = solved("MPA1a", "hermite_simpson", "mujoco")
    save_run(sol, tmp_path / "r")
    before = (tmp_path / "r" / "solution.npz").read_bytes()
    with pytest.raises(FileExistsError, match="--overwrite"):
        save_run(sol, tmp_path / "r")
    assert (tmp_path / "r" / "solution.npz").read_bytes() == before
    save_run(sol, tmp_path / "r", overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]  # no temporary leftovers


def test_stopped_early_is_not_reported_as_converged():
    base = solved("MPA1c", "hermite_simpson", "symbolic")
    sol = solve(base.problem, dataclasses.replace(base.options, max_iter=3))
    assert sol.ipopt_status == "Maximum_Iterations_Exceeded"
    assert sol.status in ("suboptimal", "failed") and not sol.success
    assert sol.iterations == 3


def test_classify_statuses():
    assert classify("Solve_Succeeded", 1e-9)[0] == "converged"
    assert classify("Solve_Succeeded", 1e-3)[0] == "suboptimal"
    assert classify("Solved_To_Acceptable_Level", 1e-9)[0] == "suboptimal"
    assert classify("Maximum_Iterations_Exceeded", 1e-2)[0] == "failed"
    assert classify("Infeasible_Problem_Detected", 1.0)[0] == "infeasible"
    assert classify("Invalid_Number_Detected", 0.0)[0] == "failed"


@pytest.mark.slow
def test_keyframe_is_met():
    """A partial intermediate keyframe (base height and link-1 angle off the keyframe-free
    motion) holds at the solution, between nodes, where the transcription's interpolant says."""
    from stc_mj import Keyframe
    from stc_mj.transcription import get_transcription
    from stc_mj.units import thesis_rows

    free = solved("MPA1a", "hermite_simpson", "symbolic", mode="thesis")
    p = free.problem
    tr = get_transcription(free.options.transcription)
    lay = tr.layout(p.duration, free.options.partitions)
    rows = thesis_rows(5, ("y0", "q1"))
    t_key = 0.9  # between the midpoint 0.875 s and the node 1.0 s
    before = rows @ tr.interpolate(lay, free.trajectory.points(), t_key)[0]
    # The centre of mass follows a fixed parabola in free flight: only the configuration can
    # move the base, so ask for a small change (+3 cm, +5 deg).
    target = before + np.array([0.03, np.radians(5.0)])
    key = Keyframe(t=t_key, rows=tuple(map(tuple, rows)), values=tuple(target), label="y0,q1")
    sol = solve(dataclasses.replace(p, keyframes=(key,)), free.options)
    assert sol.status == "converged", sol.message
    q = tr.interpolate(lay, sol.trajectory.points(), t_key)[0]
    assert rows @ q == pytest.approx(target, abs=1e-6)  # IPOPT tolerance


def test_results_get_the_umasks_permissions(tmp_path):
    """Temporary names (mkdtemp 0700, mkstemp 0600) must not leave results owner-only."""
    import os

    from stc_mj.validation import validate, write_validation

    old = os.umask(0o022)
    try:
        sol = solved("MPA1a", "hermite_simpson", "mujoco")
        run = save_run(sol, tmp_path / "r")
        write_validation(validate(sol), run, plots=False)
    finally:
        os.umask(old)
    assert run.stat().st_mode & 0o777 == 0o755
    for name in ("solution.npz", "summary.json", "validation.json", "replay.npz"):
        assert (run / name).stat().st_mode & 0o777 == 0o644, name


def test_the_exact_lower_bound_holds_with_linear_midpoint_controls():
    """With midpoint_ctrl "linear" the search for the unpowered flight fixes every control at 0;
    the rows tying midpoints to their ends then hold at once and are left out of the equality
    count. Kept in, they outnumbered the free variables: the look was skipped or IPOPT relaxed
    the fixed controls' bounds (measured: 12 iterations, controls of +-2e-9, objective 4e-19).
    Now as with free midpoints: the same 4 iterations, every control exactly 0, objective 0."""
    from stc_mj import get_example, solve

    sol = solve(get_example("MPA1c").replace(midpoint_ctrl="linear"))
    assert sol.status == "converged" and "lower bound 0 is reached" in sol.message
    assert sol.objective == 0.0 and not np.any(sol.trajectory.ctrl)
    assert sol.iterations <= 4


def test_linear_midpoint_controls_and_the_rate_cost_are_what_they_say(tmp_path):
    """midpoint_ctrl = "linear" makes every Hermite-Simpson midpoint control the mean of its
    interval's ends (an equality IPOPT meets to its tolerance); ctrl_rate_weight adds
    w * integral |du/dt / span|^2 dt, reported apart: the objective is the user's alone. Measured
    on MPA1c at 32 partitions: the node/midpoint saw-tooth (largest jump between neighbouring
    points / the schedule's range) 0.67 free, 0.25 linear, 0.04 linear with w = 1e-4."""
    import dataclasses

    from stc_mj import get_example, load_scenario, solve
    from stc_mj.nlp.resolution import resolution_ctrl_bounds

    sc = get_example("MPA1a")
    # lower_bound off: a powered plan (with "try" MPA1a is the exact unpowered flight, every
    # control 0, and the rate cost 0)
    linear = dataclasses.replace(
        sc.options, midpoint_ctrl="linear", ctrl_rate_weight=1e-4, lower_bound="off"
    )
    sol = solve(sc.problem, linear)
    assert sol.status == "converged", sol.message
    u = sol.trajectory.ctrl  # (npts, nu): nodes at even rows
    assert np.abs(u[1::2] - (u[:-1:2] + u[2::2]) / 2).max() <= 1e-8  # IPOPT's tolerance 1e-6 on
    # the scaled rows, met to ~1e-10 here
    p = sc.problem
    hi = resolution_ctrl_bounds(p.model, p.ctrl_upper, p.max_stiffness_omega_h, p.duration / 8)
    span = np.asarray(hi, float) - np.array(p.ctrl_lower)  # the NLP's bounds: the resolution's
    rate = float(np.sum(np.diff(u / span, axis=0) ** 2 / np.diff(sol.trajectory.t)[:, None]))
    # the same formula on the returned controls: equal to rounding
    assert sol.objective_regulariser == pytest.approx(1e-4 * rate, rel=1e-9, abs=1e-300)
    assert sol.objective_regulariser > 0
    # the scenario keys and their refusals
    text = (
        'name = "x"\nduration = 1.0\n[initial]\nqpos = [0, 0.5, 1.5708, -0.5236, -0.2618]\n'
        "[final]\nqpos = [1, 0.5, 1.5708, -0.5236, -0.2618]\n"
    )
    for bad, message in (
        ('midpoint_ctrl = "cubic"', "solver.midpoint_ctrl"),
        ("ctrl_rate_weight = -1", "solver.ctrl_rate_weight"),
    ):
        path = tmp_path / "bad.toml"
        path.write_text(text + f"[solver]\n{bad}\n")
        with pytest.raises(ValueError, match=message):
            load_scenario(path)


def test_refine_check_reports_the_schedule_and_motion_change(tmp_path, capsys):
    """`solve --refine-check` solves again at twice the partitions, warm-started, and reports
    the change in validation.json, summary.json and the summary line. MPA1a: both meshes end
    at the exact unpowered flight (every spring 0), so the schedule change is exactly 0 and the
    motion changes by the transcription's own error (measured 0.006 deg between 8 and 16
    partitions; bound 0.05 deg, about the replay's deviation at 8). MTB1c at 64 partitions: its
    spring2 moves by most of its range (62.7% RMS measured): reported as not mesh-converged."""
    import json

    from stc_mj.cli import main

    out = tmp_path / "r"
    assert main(["solve", "--example", "MPA1a", "--out", str(out), "--refine-check"]) == 0
    said = capsys.readouterr().out
    assert "refined from 8 to 16 partitions: schedule mesh-converged (difference 0% RMS" in said
    record = json.loads((out / "validation.json").read_text())["refine_check"]
    assert record == json.loads((out / "summary.json").read_text())["refine_check"]
    assert record["partitions"] == [8, 16] and record["status"] == "converged"
    assert record["schedule_rms"] == 0.0 and record["schedule_max"] == 0.0
    assert record["converged"] is True
    assert 0 < record["max_angle_deg"] < 0.05 and record["max_position_m"] < 1e-3
    # refused before any solve: 4096 partitions cannot be refined
    code = main(["solve", "--example", "MPA1a", "--partitions", "4096", "--refine-check",
                 "--out", str(tmp_path / "big")])  # fmt: skip
    assert code == 2
    assert "4096 partitions refined 2x is 8192, above the maximum 4096" in capsys.readouterr().err
    assert not (tmp_path / "big").exists()


@pytest.mark.slow
def test_refine_check_says_when_a_schedule_is_not_mesh_converged():
    """MTB1c solved as stated (lower_bound "off": no comparison with the unpowered flight, no
    rate cost): spring1 is barrier noise that grows with the mesh, so the schedule moves by
    8.4% RMS / 75% max of its range from 64 to 128 partitions (measured), and the check says
    so. (By default it is mesh-converged: tests/test_needed.py.)"""
    from stc_mj import get_example, solve
    from stc_mj.validation.refine import CONVERGED_RMS, refine_check

    rc = refine_check(solve(get_example("MTB1c", partitions=64).replace(lower_bound="off")))
    assert rc.status == "converged" and not rc.converged
    assert rc.schedule_rms > 2 * CONVERGED_RMS and "NOT mesh-converged" in rc.summary


def test_the_exact_lower_bound_is_returned_and_said_and_skipped_where_it_cannot_exist():
    """MPA: the unpowered flight (every spring exactly 0) meets every constraint, so power 0 is
    the optimum; the solve returns it (objective 0, not barrier noise) and says so, at every
    mesh in the same 4 iterations (measured 4 at 16..256). The cart-pole swing-up starts at
    rest: with the controls fixed its motion is decided by the start, so the look is skipped by
    counting (it took 318 iterations to give up before) and the solve is the usual one."""
    from stc_mj import get_example, load_scenario, solve

    for n in (8, 64):
        sol = solve(get_example("MPA1a", partitions=n))
        assert sol.status == "converged", sol.message
        assert sol.objective == 0.0 and np.all(sol.trajectory.ctrl == 0.0)
        assert "lower bound 0 is reached" in sol.message
        assert sol.max_constraint_violation <= 1e-6  # IPOPT's tolerance, the same NLP's rows
        assert sol.iterations <= 10
    powered = solve(get_example("MPA1a").replace(lower_bound="off"))
    assert powered.objective > 0 and "lower bound" not in powered.message
    thesis = get_example("MPA1a", mode="thesis")
    assert thesis.options.lower_bound == "off"  # the thesis's NLP as published
    cart = load_scenario(REPO / "examples" / "cartpole_swingup.toml")
    sol = solve(cart)
    assert sol.status == "converged" and "looking for a motion" not in sol.message
    assert sol.iterations == solve(cart.replace(lower_bound="off")).iterations


def test_every_constraint_row_has_its_unit():
    """Violations are named in their units (issue 17, item 5): a base slide's equation of motion
    in N, a hinge's in N.m, position defects in m or rad, velocity defects per second, the floor
    in m, a spring's control hull in N.m/rad; an angle is printed in degrees too."""
    from stc_mj import get_example
    from stc_mj.nlp import build_nlp
    from stc_mj.units import amount

    ex = get_example("MPA1c")
    nlp = build_nlp(ex.problem, ex.options)
    assert len(nlp.units) == len(nlp.labels)
    by_label = dict(zip(nlp.labels, nlp.units, strict=True))

    def unit_of(prefix: str) -> set[str]:
        return {u for lab, u in by_label.items() if lab.startswith(prefix)}

    assert unit_of("dynamics[base_x]") == {"N"}
    assert unit_of("dynamics[joint2]") == {"N.m"}
    assert unit_of("q-simpson[base_z]") == {"m"} and unit_of("q-simpson[q1]") == {"rad"}
    assert unit_of("v-simpson[q1]") == {"rad/s"}
    assert unit_of("floor z") == {"m"}
    assert unit_of("ctrl interpolant") == {"N.m/rad"}
    assert "" not in set(nlp.units)
    assert amount(0.01, "rad") == "0.01 rad (0.573 deg)"
    assert amount(2e-7, "N") == "2e-07 N"


def test_a_partial_keyframe_below_the_floor_is_refused_before_solving():
    """Issue 17, item 5: a keyframe that fixes only the base height still puts the base point
    (whose height depends on base_z alone) below the floor: refused at once, one line naming
    the keyframe, the site and the floor; a partial keyframe that fixes no site's height (one
    joint angle) is accepted."""
    from stc_mj import get_example
    from stc_mj.nlp import build_nlp
    from stc_mj.problem import Keyframe

    ex = get_example("MPA1c")
    nq = ex.problem.model.mj.nq
    base_z = tuple(float(j == 1) for j in range(nq))
    low = Keyframe(1.0, (base_z,), (-0.05,), "y0=-0.05m")
    p = dataclasses.replace(ex.problem, keyframes=(*ex.problem.keyframes, low))
    with pytest.raises(ValueError, match="keyframe 'y0=-0.05m' at t = 1 s puts site 'base'") as e:
        build_nlp(p, ex.options)
    assert "below the floor" in str(e.value) and "\n" not in str(e.value)
    joint = tuple(float(j == nq - 1) for j in range(nq))
    fine = Keyframe(1.0, (joint,), (0.3,), "q3")
    build_nlp(dataclasses.replace(ex.problem, keyframes=(*ex.problem.keyframes, fine)), ex.options)
