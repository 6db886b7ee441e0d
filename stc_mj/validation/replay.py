"""Open-loop replay of a solved stiffness schedule through MuJoCo's forward simulation.

The replay starts from the solution's first point (qpos and qvel), drives the actuators with the
controls interpolated exactly as the transcription assumes between points, sampled at the middle
of every physics step (held over the step, as MuJoCo does), and integrates with MuJoCo's RK4
(integrator "rk4", the default, whatever the model's own: the replay judges the continuous
dynamics the plan was solved for, and a first-order Euler step of 1 ms has errors of its own,
0.1 deg per interval measured on a two-link arm, that a 4th-order step does not; "model" keeps
the model's integrator) at timesteps that divide the mesh step h exactly: by default each mesh
interval takes the largest h/n that is at most the model's timestep, at most
MAX_REPLAY_TIMESTEP (2^-10 s: third-party models often use 0.01 s, whose own integration and
control-hold errors an unstable motion amplifies beyond the verdict's limits) and at most
0.2 / omega_max, omega_max the interval's stiffest spring (its stiffness at the interval's
points over its joint's smallest effective inertia over all poses, so a replay that leaves the
plan's poses stays stable), so that the spring is itself resolved by the simulation (otherwise
"diverged" would describe the simulator, not the plan) and a soft interval does not pay for a
stiff one elsewhere (the thesis's published MTC2c
schedule reaches 1000 N.m/rad in a few intervals: one step for the whole motion took 290,000
RK4 steps of 7 us). A step given explicitly is used in every interval; one that does not divide
h is refused. Contacts are disabled as in the optimisation (`Model.mj`);
joint limits and control clamping stay as the model has them.
MuJoCo's warnings are collected into the report instead of being printed or logged to a file.
"""

from __future__ import annotations

import contextlib
import copy
from collections.abc import Iterator
from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import rollout

from ..model import inverse_mass_diagonal, stiffness_per_ctrl
from ..outcome import ReplayIntegrator
from ..solution import Solution
from ..transcription import get_transcription

SIMULATION_OMEGA_DT = 0.2  # default replay step: stiffest spring's omega * dt at most this (rad)
MAX_REPLAY_TIMESTEP = 2.0**-10  # s, the default replay step's upper bound (the lamp's own step)
MAX_REPLAY_STEPS = 5_000_000  # physics steps of one replay (about 1 GB of states for the lamp)


def check_replay_size(duration: float, timestep: float) -> None:
    """Refuse a replay of more than MAX_REPLAY_STEPS physics steps (before allocating it)."""
    steps = duration / timestep
    if steps > MAX_REPLAY_STEPS:
        raise ValueError(
            f"replay timestep {timestep:.3g} s gives {steps:.3g} physics steps over "
            f"{duration:g} s; accepted: at most {MAX_REPLAY_STEPS:.0e} (a timestep >= "
            f"{duration / MAX_REPLAY_STEPS:.3g} s)"
        )


REPLAY_INTEGRATORS = tuple(i.value for i in ReplayIntegrator)
_FULL = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
_CTRL = int(mujoco.mjtState.mjSTATE_CTRL)


@dataclass(frozen=True, eq=False)
class Schedule:
    """Controls per physics step for one replay; times in seconds. Mesh interval k (of step
    h) is steps[k] equal physics steps of h / steps[k]."""

    timestep: float  # s, the smallest physics step (the stiffest interval's)
    steps: np.ndarray  # (partitions,) int, physics steps per mesh interval
    t: np.ndarray  # (nstep + 1,) physics-step boundaries, 0 .. duration
    ctrl: np.ndarray  # (nstep, nu) control held over step j
    planned_qpos: np.ndarray  # (nstep + 1, nq) the optimised path at the step boundaries
    integrator: str = "rk4"  # one of REPLAY_INTEGRATORS

    @property
    def h(self) -> float:
        """The mesh step, s."""
        return float(self.t[-1] / len(self.steps))

    @property
    def max_timestep(self) -> float:
        """The largest physics step, s (the softest interval's)."""
        return self.h / int(self.steps.min())

    @property
    def dt(self) -> np.ndarray:
        """(nstep,) the physics step of every step, s."""
        return np.repeat(self.h / self.steps, self.steps)

    @property
    def first_step(self) -> np.ndarray:
        """(partitions + 1,) index of each mesh interval's first physics step (and nstep)."""
        return np.concatenate([[0], np.cumsum(self.steps)])

    def runs(self) -> list[tuple[int, int, float]]:
        """(first step, end step, physics step in s) of each run of consecutive mesh intervals
        that share one physics step."""
        first = self.first_step
        cuts = np.concatenate([[0], np.flatnonzero(np.diff(self.steps)) + 1, [len(self.steps)]])
        return [
            (int(first[a]), int(first[b]), self.h / int(self.steps[a]))
            for a, b in zip(cuts[:-1], cuts[1:], strict=True)
        ]


@contextlib.contextmanager
def collected_warnings() -> Iterator[list[str]]:
    """Collect MuJoCo's warnings (instead of printing them and writing MUJOCO_LOG.TXT)."""
    messages: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)
    try:
        yield messages
    finally:
        mujoco.set_mju_user_warning(previous)


def physics_timestep(
    h: float, model_timestep: float, requested: float | None = None, omega_max: float = 0.0
) -> int:
    """Physics steps per mesh interval; refuses a requested step that does not divide h."""
    if requested is not None:
        if not (np.isfinite(requested) and requested > 0):
            raise ValueError(f"replay timestep must be > 0 s (got {requested})")
        n = round(h / requested)
        if n < 1 or abs(n * requested - h) > 1e-9 * h:
            raise ValueError(
                f"the control interval h = {h:.9g} s is not a whole number of physics steps of "
                f"{requested:.9g} s ({h / requested:.6g} steps); choose h/n for an integer n"
            )
        return n
    dt_max = min(model_timestep, MAX_REPLAY_TIMESTEP)
    if omega_max > 0:
        dt_max = min(dt_max, SIMULATION_OMEGA_DT / omega_max)
    return max(1, int(np.ceil(h / dt_max - 1e-9)))


def schedule(
    sol: Solution,
    model: mujoco.MjModel,
    timestep: float | None = None,
    omega: np.ndarray | None = None,
    integrator: str = "rk4",
    refine: int = 1,
    uniform: bool = False,
) -> Schedule:
    """Controls per physics step; omega: spring_omega at the solution's points, if known;
    integrator: "rk4" (default) or "model" (the model's own); refine: every interval's
    physics steps multiplied by this (the judge's finer replays); uniform: every interval at
    the stiffest interval's step."""
    if integrator not in REPLAY_INTEGRATORS:
        raise ValueError(
            f"replay integrator must be one of {', '.join(REPLAY_INTEGRATORS)} (got {integrator!r})"
        )
    integrator = ReplayIntegrator(integrator)
    p, o = sol.problem, sol.options
    tr = get_transcription(o.transcription)
    lay = tr.layout(p.duration, o.partitions)
    if timestep is not None:
        steps = np.full(o.partitions, physics_timestep(lay.h, model.opt.timestep, timestep))
    else:
        if omega is None:
            omega = spring_omega(model, sol.trajectory.qpos, sol.trajectory.ctrl)
        nodes = np.flatnonzero(lay.is_node)
        ring = np.fmax(omega, worst_pose_omega(sol, model))
        steps = np.array([
            physics_timestep(lay.h, model.opt.timestep, None, _interval_omega(ring, a, b))
            for a, b in zip(nodes[:-1], nodes[1:], strict=True)
        ])  # fmt: skip
    if uniform:
        steps = np.full(o.partitions, steps.max())
    steps = steps.astype(int) * int(refine)
    check_replay_size(p.duration, p.duration / int(steps.sum()))
    node_t = np.arange(o.partitions + 1) * lay.h
    t = np.concatenate(
        [node_t[k] + lay.h * np.arange(n) / n for k, n in enumerate(steps)] + [[p.duration]]
    )
    pts = sol.trajectory.points()
    ctrl = tr.sample(lay, pts, 0.5 * (t[:-1] + t[1:]))[2]
    planned = tr.sample(lay, pts, t)[0]
    return Schedule(lay.h / int(steps.max()), steps, t, ctrl, planned, integrator)


def worst_pose_omega(sol: Solution, m: mujoco.MjModel) -> np.ndarray:
    """(n, nu) every spring's frequency (rad/s) at the plan's stiffness and the pose of its
    joint's smallest effective inertia (Model.min_effective_inertia): what a replay that
    leaves the plan's poses may meet, so that its step stays stable wherever it goes."""
    k_per_ctrl = stiffness_per_ctrl(m)
    springs = np.flatnonzero(k_per_ctrl > 0)
    ctrl = sol.trajectory.ctrl
    out = np.zeros((ctrl.shape[0], m.nu))
    if springs.size:
        dofs = tuple(int(m.jnt_dofadr[m.actuator_trnid[j, 0]]) for j in springs)
        inertia = sol.model.min_effective_inertia(dofs)
        stiffness = np.maximum(k_per_ctrl[springs] * ctrl[:, springs], 0.0)
        out[:, springs] = np.sqrt(stiffness / inertia)
    return out


def _interval_omega(omega: np.ndarray, first: int, last: int) -> float:
    """The largest spring frequency (rad/s) at the points first..last (one mesh interval)."""
    return float(np.nanmax(omega[first : last + 1], initial=0.0))


def spring_omega(m: mujoco.MjModel, qpos: np.ndarray, ctrl: np.ndarray) -> np.ndarray:
    """Natural frequency (rad/s) of every spring-like actuator at every point, (n, nu).

    omega_j = sqrt(k_j / I_eff,j) with k_j = model.stiffness_per_ctrl * ctrl_j (the joint
    stiffness of an affine-gain joint actuator) and I_eff,j = 1 / (M^-1)_jj from MuJoCo's
    inertia at the pose. Actuators that are not springs get 0.
    """
    k_per_ctrl = stiffness_per_ctrl(m)
    springs = np.flatnonzero(k_per_ctrl > 0)
    out = np.zeros((qpos.shape[0], m.nu))
    if springs.size:
        dof = m.jnt_dofadr[m.actuator_trnid[springs, 0]]
        inv_inertia = inverse_mass_diagonal(m, np.asarray(qpos, float))[:, dof]
        stiffness = np.maximum(k_per_ctrl[springs] * ctrl[:, springs], 0.0)
        out[:, springs] = np.sqrt(stiffness * inv_inertia)
    return out


def replay_model(sol: Solution, sch: Schedule) -> mujoco.MjModel:
    """The model as the replay runs it: the schedule's step and integrator, contacts off."""
    m = copy.copy(sol.model.mj)
    m.opt.timestep = sch.timestep
    if sch.integrator == "rk4":
        m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    return m


def initial_state(m: mujoco.MjModel, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """MuJoCo's full physics state (nstate,) at qpos (nq,), qvel (nv,), for `simulate`."""
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = qpos, qvel
    state = np.empty(mujoco.mj_stateSize(m, _FULL))
    mujoco.mj_getState(m, d, state, _FULL)
    return state


def with_timestep(m: mujoco.MjModel, dt: float) -> mujoco.MjModel:
    """m itself if its timestep is dt, else a copy with timestep dt (s)."""
    if m.opt.timestep == dt:
        return m
    mm = copy.copy(m)
    mm.opt.timestep = dt
    return mm


def simulate_schedule(m: mujoco.MjModel, state: np.ndarray, sch: Schedule) -> np.ndarray:
    """The whole schedule from state (nstate,): each run of intervals that share a physics step
    is one mujoco.rollout, started where the previous one ended; (nstep + 1, nstate)."""
    out, s = [state[None, :]], state
    for a, b, dt in sch.runs():
        seg = simulate(with_timestep(m, dt), s[None, :], sch.ctrl[None, a:b])[0]
        out.append(seg[1:])
        s = seg[-1]
    return np.concatenate(out)


def simulate(m: mujoco.MjModel, states: np.ndarray, ctrl: np.ndarray) -> np.ndarray:
    """Fast path: mujoco.rollout from states (nbatch, nstate) with ctrl (nbatch, nstep, nu).

    Returns (nbatch, nstep + 1, nstate), the initial state first.
    """
    out, _ = rollout.rollout(m, mujoco.MjData(m), states, ctrl, control_spec=_CTRL)
    return np.concatenate([states[:, None, :], out], axis=1)


def simulate_naive(m: mujoco.MjModel, state: np.ndarray, ctrl: np.ndarray) -> np.ndarray:
    """Reference path: a plain mj_step loop; (nstep + 1, nstate)."""
    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, state, _FULL)
    out = [state.copy()]
    buf = np.empty_like(state)
    for u in ctrl:
        d.ctrl[:] = u
        mujoco.mj_step(m, d)
        mujoco.mj_getState(m, d, buf, _FULL)
        out.append(buf.copy())
    return np.array(out)


def split_state(m: mujoco.MjModel, states: np.ndarray) -> tuple[np.ndarray, ...]:
    """(time, qpos, qvel) from full-physics states (..., nstate): time first, then qpos, qvel."""
    return states[..., 0], states[..., 1 : 1 + m.nq], states[..., 1 + m.nq : 1 + m.nq + m.nv]


@dataclass(frozen=True, eq=False)
class Replay:
    """Optimised vs simulated paths at every physics step, in the model's coordinates (m, deg;
    the lamp's: thesis coordinates, see units.Coordinates)."""

    integrator: str
    timestep: float  # s, the smallest physics step
    t: np.ndarray  # (nstep + 1,)
    planned: np.ndarray  # (nstep + 1, nq) thesis units
    simulated: np.ndarray  # (nstep + 1, nq) thesis units
    simulated_qpos: np.ndarray  # (nstep + 1, nq) MuJoCo units
    simulated_qvel: np.ndarray
    ctrl: np.ndarray  # (nstep, nu)
    diverged: bool
    divergence: str
    warnings: tuple[str, ...]
    planned_qpos: np.ndarray | None = None  # (nstep + 1, nq) MuJoCo units; None: not kept
    max_timestep: float | None = None  # s, the largest physics step; None: timestep throughout

    @property
    def deviation(self) -> np.ndarray:
        """simulated - planned, (nstep + 1, nq): metres for positions, degrees for angles."""
        return self.simulated - self.planned


def replay_steps(rep: Replay, fmt: str = ".4g") -> str:
    """The replay's physics step as people read it: "0.000977", or "7.2e-06..0.000977" when
    the intervals' steps differ (s, the unit left to the caller)."""
    lo, hi = rep.timestep, rep.max_timestep or rep.timestep
    return f"{lo:{fmt}}" if hi <= lo * (1 + 1e-12) else f"{lo:{fmt}}..{hi:{fmt}}"


def divergence_time(divergence: str) -> float | None:
    """The time (s) a divergence message of _divergence names ("... at t = 0.25 s"), or None
    (no divergence, or one without a time): plots draw the replay up to it."""
    import re

    found = re.search(r"at t = ([-+0-9.eE]+) s", divergence)
    return float(found.group(1)) if found else None


def _divergence(m, times: np.ndarray, qpos: np.ndarray, qvel: np.ndarray, t: np.ndarray) -> str:
    """Why a replay at step boundaries t (s) diverged, or ""."""
    bad = ~(np.isfinite(qpos).all(axis=-1) & np.isfinite(qvel).all(axis=-1))
    if bad.any():
        return f"non-finite state at t = {t[np.argmax(bad)]:.6g} s"
    # MuJoCo resets the simulation (time back to 0) when it meets a bad acceleration.
    reset = np.abs(times - times[..., :1] - t) > 1e-6
    if reset.any():
        return f"MuJoCo reset the simulation (instability) at t = {t[np.argmax(reset)]:.6g} s"
    if np.abs(qvel).max() > 1e6:
        return "velocities above 1e6: the integration is unstable"
    return ""


def replay(sol: Solution, *, timestep: float | None = None, sch: Schedule | None = None) -> Replay:
    """Simulate the whole flight open-loop from the first point (see module docstring).

    sch: the schedule, if already computed (validate shares one between both replays)."""
    if sch is None:
        sch = schedule(sol, sol.model.mj, timestep)
    m = replay_model(sol, sch)
    tr = sol.trajectory
    s0 = initial_state(m, tr.qpos[0], tr.qvel[0])
    with np.errstate(all="ignore"), collected_warnings() as messages:
        states = simulate_schedule(m, s0, sch)
    times, qpos, qvel = split_state(m, states)
    why = _divergence(m, times, qpos, qvel, sch.t)
    if messages and not why:
        why = f"MuJoCo warned: {messages[0]}"
    return Replay(
        integrator=mujoco.mjtIntegrator(m.opt.integrator).name.removeprefix("mjINT_"),
        timestep=sch.timestep,
        t=sch.t,
        planned=sol.model.coordinates.from_qpos(sch.planned_qpos),
        simulated=sol.model.coordinates.from_qpos(qpos),
        simulated_qpos=qpos,
        simulated_qvel=qvel,
        ctrl=sch.ctrl,
        diverged=bool(why),
        divergence=why,
        warnings=tuple(messages),
        planned_qpos=sch.planned_qpos,
        max_timestep=sch.max_timestep,
    )


@dataclass(frozen=True, eq=False)
class IntervalErrors:
    """Error after one interval simulated from the optimised state at its start; thesis units."""

    error: np.ndarray  # (partitions, nq): simulated - optimised at each interval's end node
    base_m: np.ndarray  # (partitions,) Euclidean base-point error, m
    angle_deg: np.ndarray  # (partitions,) largest absolute-angle error, deg
    diverged: bool


def interval_replay(
    sol: Solution, *, timestep: float | None = None, sch: Schedule | None = None
) -> IntervalErrors:
    """Restart at every node from the optimised (qpos, qvel) and simulate one interval."""
    if sch is None:
        sch = schedule(sol, sol.model.mj, timestep)
    m = replay_model(sol, sch)
    tr = sol.trajectory
    nodes = np.flatnonzero(tr.is_node)
    starts = np.array([initial_state(m, tr.qpos[i], tr.qvel[i]) for i in nodes[:-1]])
    first = sch.first_step
    ends = np.empty_like(starts)
    with np.errstate(all="ignore"), collected_warnings() as messages:
        for n in np.unique(sch.steps):  # one batched rollout per physics step
            ks = np.flatnonzero(sch.steps == n)
            ctrl = np.stack([sch.ctrl[first[k] : first[k] + n] for k in ks])
            ends[ks] = simulate(with_timestep(m, sch.h / int(n)), starts[ks], ctrl)[:, -1]
    times, qpos, qvel = split_state(m, ends)
    coords = sol.model.coordinates
    err = coords.from_qpos(qpos) - coords.from_qpos(tr.qpos[nodes[1:]])
    reset = np.abs(times - starts[:, 0] - sch.h) > 1e-6
    diverged = bool(messages) or bool(reset.any()) or not np.isfinite(err).all()
    err[reset] = np.nan
    base, angle = position_angle(coords, err)
    return IntervalErrors(err, base, angle, diverged)


def position_angle(coords, dev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row of dev (..., nq) in coordinates: the Euclidean norm of the position coordinates
    (the lamp's base point; a generic model's slides), m, and the largest absolute angle, deg;
    0 where a model has none."""
    shape = dev.shape[:-1]
    pos = list(coords.position)
    base = np.linalg.norm(dev[..., pos], axis=-1) if pos else np.zeros(shape)
    ang = dev[..., coords.is_angle]
    angle = np.abs(ang).max(axis=-1) if ang.shape[-1] else np.zeros(shape)
    return base, angle
