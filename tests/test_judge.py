"""The judge's own error bar (validation/judge.py): the replay's integration error is estimated
by a second replay at half the step, reported, and kept below a tenth of the thresholds by
refining the default step; the reported deviation agrees with an independent continuous-control
reference (SciPy's DOP853 on MuJoCo's forward dynamics, the control evaluated at every stage)."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import stc_mj
from stc_mj.transcription import get_transcription
from stc_mj.validation.judge import JUDGE_SHARE

pytest.importorskip("dm_control")

ARM = """name = "arm_power"
model = "pkg:dm_control/suite/reacher.xml"
duration = 1.0
partitions = 50
objective = "power"
[initial]
shoulder = 0.0
wrist = 0.0
[initial.velocity]
qvel = [0.0, 0.0]
[final]
shoulder = 120.0
wrist = -90.0
[final.velocity]
qvel = [0.0, 0.0]
"""


def _continuous_reference(sol, times: np.ndarray) -> np.ndarray:
    """(len(times), nq) coordinates (m, deg) of MuJoCo's forward dynamics integrated by DOP853
    with the transcription's control interpolant evaluated wherever the integrator asks."""
    m = sol.model.mj
    d = mujoco.MjData(m)
    tr = get_transcription(sol.options.transcription)
    lay = tr.layout(sol.problem.duration, sol.options.partitions)
    pts = sol.trajectory.points()

    def rhs(t, x):
        d.qpos[:], d.qvel[:] = x[: m.nq], x[m.nq :]
        d.ctrl[:] = tr.sample(lay, pts, np.array([t]))[2][0]
        mujoco.mj_forward(m, d)
        return np.concatenate([d.qvel, d.qacc])

    x0 = np.concatenate([sol.trajectory.qpos[0], sol.trajectory.qvel[0]])
    r = solve_ivp(rhs, (0.0, times[-1]), x0, method="DOP853", rtol=1e-11, atol=1e-12, t_eval=times)
    return sol.model.coordinates.from_qpos(r.y[: m.nq].T)


@pytest.mark.slow
def test_two_link_arm_power_deviation_agrees_with_a_continuous_control_reference(tmp_path: Path):
    scenario = tmp_path / "arm.toml"
    scenario.write_text(ARM)
    sol = stc_mj.solve(stc_mj.load_scenario(scenario))
    assert sol.success
    for integrator in ("rk4", "model"):
        v = stc_mj.validate(sol, integrator=integrator)
        reference = _continuous_reference(sol, v.replay.t)
        true_dev = float(np.abs(reference - v.replay.planned).max())
        # Within 2x of the continuous-control reference (the criterion); the deviation
        # here is the plan's own discretisation error (0.27 deg), not the judge's.
        assert true_dev / 2 <= v.max_angle_deviation_deg <= 2 * true_dev, (integrator, true_dev)
        err = v.judge_error
        assert err is not None and err.share <= JUDGE_SHARE
        # The error bar bounds the replay's distance to the reference (Richardson, p = 2).
        sim_vs_ref = float(np.abs(v.replay.simulated - reference).max())
        assert sim_vs_ref <= 2 * err.angle_deg + 1e-6, (integrator, sim_vs_ref, err)
        record = v.to_dict()["judge_error"]
        assert record["angle_deg"] == pytest.approx(err.angle_deg)
        json.dumps(record)


def test_a_coarse_given_step_is_flagged_not_hidden():
    """A --replay-timestep of 2^-6 s on MPA1c's powered plan: the judge's own error (about
    0.17 deg) is as large as the deviation it reports; the error bar and the reason say so.
    (MPA1c's optimum, the unpowered flight, has no controls to sample: its judge error is
    1e-9 deg at that step.)"""
    # free midpoint controls: the node/midpoint saw-tooth whose sampling the coarse step
    # misses (with the default's linear midpoints the schedule is smooth: 0.002 deg at 2^-6 s)
    example = stc_mj.get_example("MPA1c")
    sol = stc_mj.solve(example.replace(lower_bound="off", midpoint_ctrl="free"))
    fine = stc_mj.validate(sol)
    assert fine.judge_error is not None and fine.judge_error.share <= JUDGE_SHARE
    coarse = stc_mj.validate(sol, timestep=2.0**-6)
    err = coarse.judge_error
    assert err is not None and err.share > JUDGE_SHARE and "the step was given" in err.note
    assert err.angle_deg > 10 * fine.judge_error.angle_deg
    assert "the judge's own integration error" in coarse.reasons[0]
