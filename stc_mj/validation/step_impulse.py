"""The floor's impulse on each contact site over one physics step, as MuJoCo's integrator
applies it.

A contact force sampled at the state that starts a step is what MuJoCo's Euler and implicit
integrators apply over the whole step, so force x timestep is the step's impulse. The RK4
integrator instead evaluates the dynamics at four stage states and applies the weighted mean
(1/6, 1/3, 1/3, 1/6) of their accelerations; at an impact the contact force grows from 0 to
thousands of newtons within one step, and the force at the step's start is not its mean (the
builder Luxo's landing: 4.73 N.s upward by the start-of-step samples over the impact window,
against 4.16 N.s from the lamp's momentum balance). `step_impulse` re-evaluates the stages on
a scratch MjData and weights their site forces as RK4 weights the accelerations; the stages'
final state is MuJoCo's own step to round-off (tests/test_contact_replay.py checks it), so
the impulses are the ones the simulation applied.
"""

from __future__ import annotations

import mujoco
import numpy as np

from .contact_sites import SiteContacts

_RK4_A = ((0.5, 0.0, 0.0), (0.0, 0.5, 0.0), (0.0, 0.0, 1.0))  # MuJoCo's RK4 tableau
_RK4_B = (1 / 6, 1 / 3, 1 / 3, 1 / 6)
_RK4_C = (0.5, 0.5, 1.0)


def step_impulse(
    m: mujoco.MjModel,
    d: mujoco.MjData,
    meter: SiteContacts,
    force: np.ndarray,
    scratch: mujoco.MjData,
) -> np.ndarray:
    """(nsites, 3) N.s, world axes: the floor's impulse on each site over the step from d.

    Args:
        m: the contact model.
        d: its data after `mj_forward` at the step's starting state and control (unchanged).
        meter: the sites' contact meter of m.
        force: (nsites, 3) N, meter.measure(d).force (the first stage's site forces).
        scratch: an MjData of m for the stages (overwritten).
    """
    h = m.opt.timestep
    if m.opt.integrator != mujoco.mjtIntegrator.mjINT_RK4:
        return np.asarray(force, float) * h
    return rk4_stages(m, d, meter, force, scratch)[0]


def rk4_stages(
    m: mujoco.MjModel,
    d: mujoco.MjData,
    meter: SiteContacts,
    force: np.ndarray,
    scratch: mujoco.MjData,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(impulse (nsites, 3) N.s, qpos (nq,), qvel (nv,)): MuJoCo's RK4 step from d rebuilt
    stage by stage, with the stages' site forces weighted into the step's impulse and the
    state the step ends at (the check that the stages are MuJoCo's)."""
    h = m.opt.timestep
    qpos0, qvel0, act0 = d.qpos.copy(), d.qvel.copy(), d.act.copy()
    slopes = [(d.qvel.copy(), d.qacc.copy(), d.act_dot.copy())]
    impulse = _RK4_B[0] * np.asarray(force, float)
    scratch.ctrl[:] = d.ctrl
    scratch.qfrc_applied[:] = d.qfrc_applied
    scratch.xfrc_applied[:] = d.xfrc_applied
    scratch.qacc_warmstart[:] = d.qacc_warmstart
    for i, row in enumerate(_RK4_A):
        dq = sum(a * s[0] for a, s in zip(row, slopes, strict=False))
        dv = sum(a * s[1] for a, s in zip(row, slopes, strict=False))
        da = sum(a * s[2] for a, s in zip(row, slopes, strict=False))
        scratch.qpos[:] = qpos0
        mujoco.mj_integratePos(m, scratch.qpos, np.asarray(dq, float), h)
        scratch.qvel[:] = qvel0 + h * dv
        scratch.act[:] = act0 + h * da
        scratch.time = d.time + h * _RK4_C[i]
        mujoco.mj_forward(m, scratch)
        slopes.append((scratch.qvel.copy(), scratch.qacc.copy(), scratch.act_dot.copy()))
        impulse += _RK4_B[i + 1] * meter.measure(scratch).force
    dq = sum(b * s[0] for b, s in zip(_RK4_B, slopes, strict=True))
    dv = sum(b * s[1] for b, s in zip(_RK4_B, slopes, strict=True))
    qpos = qpos0.copy()
    mujoco.mj_integratePos(m, qpos, np.asarray(dq, float), h)
    return impulse * h, qpos, qvel0 + h * np.asarray(dv, float)
