"""MuJoCo's judgement of a plan with contact phases: the plan replayed with contacts on.

A contact plan carries its own floor forces (the NLP's variables); the judge drops them and lets
MuJoCo's soft contact push instead (`contact_model`). The plan is sampled at the contact model's
physics steps with the transcription's own interpolant (controls at every step's middle, held
over the step, as the contact-free replay does; forces linear between the plan's points, for
comparison only), lowered by the soft contact's resting penetration (found at t = 0 when the
motion starts on the floor), and replayed twice, on a contact model whose damping the plan's
stances need (the drift MuJoCo's contact would allow, `contact_drift`, within DRIFT_SHARE of
the slip limit):

- open loop: the plan's controls alone. A stance on a crouched leg is unstable (an inverted
  pendulum), so this says how sensitive the plan is, not whether it is sound;
- stabilised: with the time-varying LQR of `contact_replay` (linearised with contacts on),
  corrections clipped to the control bounds, its tolerances TRACK_SHARE of the limits. This
  is what the verdict (`contact_verdict`) judges, as a robot following the plan would:
  positions within max_base_deviation_m, angles within
  max_angle_deviation_deg over the whole motion; every planned take-off and landing replayed
  within one mesh step; penetration, slip and the stance force's error within their limits.

Also: every interval replayed alone with contacts on from the plan's (lowered) state at its
start, open loop, the local consistency check of the contact-free judge; and the stabilised
replay again at half the physics step (`step_check`): where the two part by more than
STEP_CHECK_SHARE of the limits, the replay is the simulator's, not the plan's, and the verdict
says it cannot rest on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from ..contacts import vertical_base_dof
from ..phases import boundaries
from ..solution import Solution
from ..transcription import get_transcription
from .checks import invariants
from .contact_drift import DriftPrediction, drift_timeconst, launches, predicted_drift
from .contact_model import contact_model, lowered, resting_offset
from .contact_replay import ContactReference, ContactTracking, track_contact
from .contact_sites import ContactReport, contact_report
from .replay import (
    IntervalErrors,
    Replay,
    collected_warnings,
    initial_state,
    position_angle,
    simulate,
    split_state,
    with_timestep,
)


@dataclass(frozen=True, eq=False)
class ContactJudgement:
    """Everything the contact judge measured (lengths m, angles deg, forces share of m g)."""

    settings: dict  # the contact model's choices (contact_model)
    resting_offset_m: float  # how far the plan was lowered into the floor
    reference: ContactReference
    open_loop: ContactTracking
    stabilised: ContactTracking
    report: ContactReport  # of the stabilised replay
    open_loop_report: ContactReport
    model: mujoco.MjModel  # the contact model the replays ran on
    flights: tuple[dict, ...] = ()  # the plan's momentum drift in each flight (flight_drifts)
    step_check: dict | None = None  # the stabilised replay again at half the step (step_check)
    drift: DriftPrediction | None = None  # MuJoCo's contact drift J'v / b along the plan
    launches: tuple[dict, ...] = ()  # the stabilised replay's centre of mass in each flight
    impacts: tuple[dict, ...] = ()  # the plan's landing impulses against MuJoCo's (impacts)

    def to_dict(self) -> dict[str, Any]:
        """validation.json's "contact" block."""
        return {
            "settings": self.settings,
            "resting_offset_m": self.resting_offset_m,
            "flights": list(self.flights),
            "step_check": self.step_check,
            "drift": None if self.drift is None else self.drift.to_dict(),
            "stabilised": self.stabilised.to_dict()
            | self.report.to_dict()
            | {"launches": list(self.launches), "impacts": list(self.impacts)},
            "open_loop": self.open_loop.to_dict()
            | {
                k: v
                for k, v in self.open_loop_report.to_dict().items()
                if k in ("force_rms_of_weight", "final_position_error_m", "final_angle_error_deg")
            },
        }


def planned_events(sol: Solution) -> dict[str, tuple[tuple[float, ...], tuple[float, ...]]]:
    """site -> (take-off times, landing times) of the plan's phases, s."""
    p = sol.problem
    assert p.contact is not None
    phases = sol.phases  # with free durations, as solved
    b = boundaries(phases)
    out = {}
    for s in p.contact.sites:
        on = [s in ph.sites for ph in phases]
        off = tuple(float(b[i + 1]) for i in range(len(on) - 1) if on[i] and not on[i + 1])
        land = tuple(float(b[i + 1]) for i in range(len(on) - 1) if not on[i] and on[i + 1])
        out[s] = (off, land)
    return out


def reference(sol: Solution, m: mujoco.MjModel) -> tuple[ContactReference, float]:
    """The plan at the contact model's physics steps, lowered by the resting offset."""
    p, o = sol.problem, sol.options
    assert p.contact is not None and sol.trajectory.contact_force is not None
    tr = get_transcription(o.transcription)
    lay = sol.layout
    dt = m.opt.timestep
    nstep = round(p.duration / dt)
    t = np.arange(nstep + 1) * dt
    t[-1] = min(t[-1], p.duration)
    pts = sol.trajectory.points()
    q, v, _ = tr.sample(lay, pts, t)
    ctrl = tr.sample(lay, pts, (np.arange(nstep) + 0.5) * dt)[2]
    force = sol.trajectory.contact_force_at(t)
    force = with_impulses(force, sol.trajectory, dt)
    offset = 0.0
    starts_on_floor = p.phases[0].kind == "stance"
    if starts_on_floor and _has_vertical_base(m):
        offset = resting_offset(m, q[0], ctrl[0], p.contact.sites).offset_m
        q = lowered(m, q, offset)
    lo, hi = actuator_limits(m, p.ctrl_lower, p.ctrl_upper)
    impacts = impact_steps(sol.trajectory, dt, nstep)
    return ContactReference(t, q, v, ctrl, force, p.contact.sites, lo, hi, impacts), offset


def impact_steps(tr, dt: float, nstep: int) -> tuple[int, ...]:
    """The physics steps across which the plan lands with an impact: the step that ends at
    each impact's node, or, with free phase durations, the step the node falls in: the
    reference before it samples the pre-impact velocity, after it the post-impact one."""
    if tr.impact_index is None:
        return ()
    steps = (math.ceil(float(tr.t[k]) / dt - 1e-9) - 1 for k in tr.impact_index)
    return tuple(k for k in steps if 0 <= k < nstep)


def with_impulses(force: np.ndarray, tr, dt: float) -> np.ndarray:
    """The planned forces at the physics steps (len(t), nsite, 3) N with every landing's impulse
    (N.s) spread over the physics step that starts at its node, as a force of impulse / dt: the
    interval averages then carry the momentum the plan's impact takes out."""
    if tr.impulse is None:
        return force
    out = force.copy()
    for k, impulse in zip(tr.impact_index, tr.impulse, strict=True):
        step = min(round(float(tr.t[k]) / dt), len(out) - 1)
        out[step] += impulse / dt
    return out


def actuator_limits(m: mujoco.MjModel, lower, upper) -> tuple[np.ndarray, np.ndarray]:
    """The bounds a correction is clipped to: the actuators' own ctrlrange where the model
    limits them (a plan may keep a margin inside it for the feedback), else the plan's."""
    lo, hi = np.array(lower, float), np.array(upper, float)
    limited = np.asarray(m.actuator_ctrllimited, bool)
    lo[limited] = m.actuator_ctrlrange[limited, 0]
    hi[limited] = m.actuator_ctrlrange[limited, 1]
    return lo, hi


def _has_vertical_base(m: mujoco.MjModel) -> bool:
    try:
        vertical_base_dof(m)
    except ValueError:
        return False
    return True


def judged_step(sol: Solution) -> float:
    """The mesh step the contact model is set up for, s: the plan's h, or with free phase
    durations the largest step at most the smallest interval that divides the duration (the
    physics step must divide the whole motion; the plan's nodes then fall between steps)."""
    if not sol.free_durations:
        return sol.h
    d = sol.problem.duration
    return d / math.ceil(d / sol.h - 1e-9)


# MuJoCo's predicted drift over a planned stance at most this share of the slip limit: the
# contact's damping is chosen for it (contact_drift). The hopper's hop: 13 mm at the default
# damping (solref time constant h / 5), 1 mm at the 0.38 ms this gives.
DRIFT_SHARE = 0.5
# The tracker's tolerances as a share of the verdict's limits (an error of a tolerance costs as
# much as a tenth of a control's span). The hop at 0.38 ms, measured: with the limits
# themselves (1 cm, 1 deg) the heel landed 25.0 ms late and the floor force was 12.9% off; with
# half of them 23.5 ms and 9.1%.
TRACK_SHARE = 0.5
# The landing attitude's tolerance in flight (contact_replay.attitude_costs) as a share of the
# penetration limit: 0.3 mm for the 2 mm default. The hop, measured: 1 mm landed the heel
# 25.2 ms late (one step: 25 ms), 0.3 mm 22.7 ms, 0.1 mm 22.3 ms.
ATTITUDE_SHARE = 0.15


def judge_contact(
    sol: Solution,
    max_position_m: float,
    max_angle_deg: float,
    max_slip_m: float = 0.002,
    max_penetration_m: float = 0.002,
) -> ContactJudgement:
    """Build the contact model (its damping chosen from the plan's predicted drift), sample the
    plan, replay it open loop and stabilised."""
    p = sol.problem
    assert p.contact is not None
    h, sites, floor = judged_step(sol), p.contact.sites, p.contact.floor
    allowed = DRIFT_SHARE * max_slip_m
    m, settings = contact_model(sol.model, h, sites, floor)
    ref, offset = reference(sol, m)
    drift = predicted_drift(m, ref)
    needed = None
    for _ in range(3):  # the drift's integral depends a little on the step it is sampled at
        if settings["solref_from_model"]:
            break
        more = drift_timeconst(drift, settings["timeconst_s"], allowed)
        if more is None:
            break
        m_more, s_more = contact_model(sol.model, h, sites, floor, damping_timeconst=more)
        if s_more["timeconst_s"] >= settings["timeconst_s"]:
            break  # at the floor MIN_TIMECONST_PER_H h: no smaller time constant to take
        needed, m, settings = more, m_more, s_more
        ref, offset = reference(sol, m)
        drift = predicted_drift(m, ref)
    settings["damping_timeconst_needed_s"] = needed
    open_loop = track_contact(m, ref, feedback=False, impulses=False)
    track = _tracking(max_position_m, max_angle_deg, max_penetration_m)
    stabilised = track_contact(m, ref, feedback=True, **track)
    events = planned_events(sol)
    check = step_check(sol, m, stabilised, track, (max_position_m, max_angle_deg))
    return ContactJudgement(
        settings=settings,
        resting_offset_m=offset,
        reference=ref,
        open_loop=open_loop,
        stabilised=stabilised,
        report=contact_report(m, ref, stabilised, events, interval_s=sol.h),
        open_loop_report=contact_report(m, ref, open_loop, events, interval_s=sol.h),
        model=m,
        flights=flight_drifts(sol),
        step_check=check,
        drift=drift,
        launches=launches(sol, m, ref, stabilised),
        impacts=impacts(sol, ref, stabilised),
    )


def impacts(sol: Solution, ref: ContactReference, tracking: ContactTracking) -> tuple[dict, ...]:
    """Per landing with an impact: the floor's impulse on each site, planned (the impulse and
    the force) and MuJoCo's in the stabilised replay (its per-step impulses as the integrator
    applied them, `step_impulse`), both integrated from half a mesh step before the planned
    touchdown to one after it (N.s, world axes): a replay that lands a little early or late
    still has its impact inside the window."""
    tr = sol.trajectory
    if tr.impact_index is None:
        return ()
    if tracking.site_impulse is None:
        raise ValueError("impacts needs a replay run with impulses=True")
    dt, h = float(ref.t[1] - ref.t[0]), sol.h
    out = []
    for k in tr.impact_index:
        t = float(tr.t[k])
        steps = (ref.t[:-1] >= t - 0.5 * h - 1e-12) & (ref.t[:-1] < t + h - 1e-12)
        planned = ref.contact_force[:-1][steps].sum(axis=0) * dt  # (nsite, 3)
        replayed = tracking.site_impulse[steps].sum(axis=0)
        out.append(
            {
                "t_s": t,
                "window_s": [t - 0.5 * h, t + h],
                "planned_Ns": {s: planned[j].tolist() for j, s in enumerate(ref.sites)},
                "replayed_Ns": {s: replayed[j].tolist() for j, s in enumerate(ref.sites)},
            }
        )
    return tuple(out)


# The contact replay's own step error at most this share of the limits, or the verdict cannot
# rest on it (as JUDGE_SHARE for the contact-free judge, judge.py).
STEP_CHECK_SHARE = 0.1


def _tracking(max_position_m: float, max_angle_deg: float, max_penetration_m: float) -> dict:
    """The tracker's settings from the verdict's limits (track_contact's keywords)."""
    return {
        "position_tol_m": TRACK_SHARE * max_position_m,
        "angle_tol_deg": TRACK_SHARE * max_angle_deg,
        "attitude_tol_m": ATTITUDE_SHARE * max_penetration_m,
    }


def step_check(
    sol: Solution,
    m: mujoco.MjModel,
    stabilised: ContactTracking,
    track: dict,
    limits: tuple[float, float],
) -> dict:
    """The stabilised replay again on the contact model at half its physics step (the same
    solref, gains and reference resampled): the largest difference between the two replays at
    the coarse steps in the model's coordinates (`coordinate_deviation`: position m, angle deg),
    and as a share of the limits. Soft contact
    and its tracker are stiff: with the earlier contact (solref (h / 5, 1)) the hopper's hop
    replayed 1.01 cm off the plan at 1.25 ms and 12.5 cm at 0.625 ms; with the damping its
    stances need (contact_drift) the two replays agree to 0.08 mm / 0.022 deg (measured), and
    a verdict needs this difference to be small."""
    fine = with_timestep(m, m.opt.timestep / 2)
    ref, _ = reference(sol, fine)
    st = track_contact(fine, ref, feedback=True, impulses=False, **track)
    n = len(stabilised.t)
    diff = np.full((n, m.nv), np.inf)
    if not st.diverged and not stabilised.diverged:
        for k in range(n):
            mujoco.mj_differentiatePos(m, diff[k], 1.0, stabilised.qpos[k], st.qpos[2 * k])
    pos, ang = coordinate_deviation(sol, diff)
    pos_m, ang_deg = float(pos.max(initial=0.0)), float(ang.max(initial=0.0))
    share = max(pos_m / limits[0], ang_deg / limits[1])
    return {
        "timestep_s": float(fine.opt.timestep),
        "max_position_difference_m": pos_m if math.isfinite(pos_m) else None,
        "max_angle_difference_deg": ang_deg if math.isfinite(ang_deg) else None,
        "share_of_limits": share if math.isfinite(share) else None,
        "diverged": bool(st.diverged),
    }


def coordinate_deviation(sol: Solution, deviation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(position (n,) m, angle (n,) deg): deviations (n, nv) in the qpos tangent (a replay
    minus its plan, or two replays) in the model's coordinates, as every verdict measures them:
    the Euclidean norm of the position coordinates (the lamp's base point, a generic model's
    slides) and the largest angle coordinate (the lamp's absolute link angles, a generic
    model's hinges). The coordinates are linear in qpos (hinges and slides, nq = nv), so they
    map the tangent as they map qpos; a non-finite row stays non-finite."""
    cs = sol.model.coordinates
    with np.errstate(invalid="ignore"):
        return position_angle(cs, cs.from_qpos(np.asarray(deviation, float)))


def flight_drifts(sol: Solution) -> tuple[dict, ...]:
    """The plan's own free-flight invariants in every flight phase: with no floor force the
    horizontal momentum, the vertical momentum plus M g t and the angular momentum about the
    centre of mass are constant, so their drift (max - min over the phase's points, N.s and
    kg.m^2/s) measures how far the plan's motion between its points leaves Newton's laws (a
    mesh that does not resolve the motion: the dynamics hold at the points, the momentum between
    them does not follow). momentum_scale_Ns: M times the largest centre-of-mass speed in the
    phase, for scale."""
    tr, m = sol.trajectory, sol.model.mj
    b = boundaries(sol.phases)
    out = []
    for i, ph in enumerate(sol.phases):
        if ph.kind != "flight":
            continue
        on = (tr.t >= b[i] - 1e-9) & (tr.t <= b[i + 1] + 1e-9)
        # a landing with an impact ends the flight at its pre-impact velocity
        inv = invariants(m, tr.t[on], tr.qpos[on], tr.qvel_before()[on])
        mass = float(m.body_subtreemass[0])
        g = -float(m.opt.gravity[2])
        vz = inv.momentum_z_plus_mgt / mass - g * inv.t
        speed = float(np.hypot(inv.momentum_x / mass, vz).max(initial=0.0))
        out.append(
            {"start_s": float(b[i]), "end_s": float(b[i + 1])}
            | inv.drift
            | {"momentum_scale_Ns": mass * speed}
        )
    return tuple(out)


def as_replay(sol: Solution, j: ContactJudgement, tracking: ContactTracking) -> Replay:
    """A contact replay in the shape of the contact-free one (plots, viewer, validation.json)."""
    cs = sol.model.coordinates
    return Replay(
        integrator=str(j.settings["integrator"]),
        timestep=float(j.model.opt.timestep),
        t=tracking.t,
        planned=cs.from_qpos(j.reference.qpos),
        simulated=cs.from_qpos(tracking.qpos),
        simulated_qpos=tracking.qpos,
        simulated_qvel=tracking.qvel,
        ctrl=tracking.ctrl,
        diverged=tracking.diverged,
        divergence=tracking.divergence,
        warnings=tracking.warnings,
        planned_qpos=j.reference.qpos,
    )


def interval_errors(sol: Solution, j: ContactJudgement) -> IntervalErrors:
    """Every mesh interval replayed alone, open loop with contacts on, from the (lowered) plan
    at its start; errors at its end in the model's coordinates (m, deg). With free phase
    durations an interval runs from the physics step nearest its start node to the one nearest
    its end node, and is compared with the plan there."""
    m, ref = j.model, j.reference
    dt = float(m.opt.timestep)
    k = np.round(sol.layout.nodes / dt).astype(int)
    k[-1] = len(ref.ctrl)
    cs = sol.model.coordinates
    counts = np.diff(k)
    with np.errstate(all="ignore"), collected_warnings() as messages:
        if np.all(counts == counts[0]):  # mujoco.rollout, every interval at once
            n, parts = int(counts[0]), len(counts)
            starts = np.array(
                [initial_state(m, ref.qpos[i * n], ref.qvel[i * n]) for i in range(parts)]
            )
            ctrl = ref.ctrl[: parts * n].reshape(parts, n, -1)
            end = split_state(m, simulate(m, starts, ctrl)[:, -1, :])[1]
        else:
            end = np.array(
                [
                    split_state(
                        m,
                        simulate(
                            m,
                            initial_state(m, ref.qpos[a], ref.qvel[a])[None, :],
                            ref.ctrl[a:b][None, :, :],
                        )[:, -1, :],
                    )[1][0]
                    for a, b in zip(k[:-1], k[1:], strict=True)
                ]
            )
    diverged = bool(messages)
    err = cs.from_qpos(end) - cs.from_qpos(ref.qpos[k[1:]])
    diverged = diverged or not np.isfinite(err).all()
    base, angle = position_angle(cs, err)
    return IntervalErrors(err, base, angle, diverged)
