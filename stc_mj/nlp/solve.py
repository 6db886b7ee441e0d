"""Build the collocation NLP for a Problem, solve it with IPOPT, return a Solution.

Constraints (all in MuJoCo units): the transcription's defects; the equations of motion at the
transcription's dynamics points, qfrc_inverse - qfrc_actuator = 0 (N, N.m), from the chosen
backend; the initial and final pose and any keyframes (poses or velocities); the floor (every
moving site's z >= 0 m at every point but the two pose instants); the model's joint ranges;
control bounds; optionally the mesh-resolution bounds.

Any MJCF model with hinge and slide joints works (see `check_model` for what is refused); the
optimisation is contact-free (`model.load_model` disables contacts, in the replay too).
"""

from __future__ import annotations

import contextlib
import functools
import math
import signal
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass

import casadi as ca
import mujoco
import numpy as np

from ..dynamics.inverse import STOP, MujocoResidual
from ..dynamics.kinematics import Kinematics, check_joints, kinematics
from ..dynamics.planar import planar_chain
from ..dynamics.symbolic import SymbolicModel, symbolic_model
from ..guesses import initial_guess, warm_start
from ..model import (
    actuator_names,
    inverse_mass_diagonal,
    joint_names,
    load_model,
    stiffness_per_ctrl,
)
from ..objectives import node_sum_expression, objective_expression
from ..problem import Problem
from ..solution import Solution, Trajectory
from ..transcription import Points, get_transcription
from ..units import coordinates

# IPOPT return statuses that mean "stopped before convergence, the point may still be usable".
_STOPPED_EARLY = {
    "Solved_To_Acceptable_Level",
    "Maximum_Iterations_Exceeded",
    "Maximum_CpuTime_Exceeded",
    "Maximum_WallTime_Exceeded",
    "Search_Direction_Becomes_Too_Small",
    "Feasible_Point_Found",
    "User_Requested_Stop",
    "Restoration_Failed",
}
_INFEASIBLE = {"Infeasible_Problem_Detected"}
FEASIBILITY_TOL = 1e-6  # largest violation (N.m, m, rad) of a point we call feasible


@dataclass(frozen=True, eq=False)
class _Constraints:
    g: ca.MX
    lower: np.ndarray
    upper: np.ndarray
    labels: tuple[str, ...]
    dynamics: np.ndarray  # bool mask of the equation-of-motion rows


def hessian_kind(problem: Problem) -> str:
    """IPOPT's hessian_approximation. "auto" is "exact" for both backends: automatic
    differentiation (symbolic) or central differences of MuJoCo's Jacobians (mujoco). Measured
    on the 27 examples, IPOPT's L-BFGS ("limited-memory") is 2x faster per solve on the power
    examples but stops at 1000 iterations on the centre-of-mass-path ones, and starting exact
    steps from where L-BFGS stopped was slower than exact from the start."""
    return "exact" if problem.hessian == "auto" else problem.hessian


def classify(ipopt_status: str, violation: float) -> tuple[str, str]:
    """(status, message) from IPOPT's return status and the measured max violation."""
    if ipopt_status == "Solve_Succeeded":
        if violation <= FEASIBILITY_TOL:
            return "converged", "IPOPT converged to the requested tolerance"
        return "suboptimal", f"IPOPT reported success but the max violation is {violation:.3g}"
    if ipopt_status in _INFEASIBLE:
        return "infeasible", "IPOPT converged to a point of locally minimal infeasibility"
    if ipopt_status in _STOPPED_EARLY:
        if violation <= FEASIBILITY_TOL:
            return "suboptimal", f"stopped early ({ipopt_status}) at a feasible point"
        return "failed", f"stopped early ({ipopt_status}) at an infeasible point"
    return "failed", f"IPOPT failed: {ipopt_status}"


def _inertia_coordinates(m: mujoco.MjModel) -> list[int]:
    """The qpos entries the inertia depends on (probed at random poses): a free base's
    translations and rotation, and a fixed base's first hinge, drop out."""
    rng = np.random.default_rng(0)
    q = rng.uniform(-2, 2, (3, m.nq))
    base = inverse_mass_diagonal(m, q)
    keep = []
    for k in range(m.nq):
        qk = q.copy()
        qk[:, k] += 0.3
        if np.abs(inverse_mass_diagonal(m, qk) - base).max() > 1e-9 * np.abs(base).max():
            keep.append(k)
    return keep


def min_effective_inertia(m: mujoco.MjModel, dofs: list[int]) -> np.ndarray:
    """Smallest 1/(M^-1)_jj over poses for each dof j (kg.m^2 or kg): a grid of 73 values per
    coordinate the inertia depends on (hinges over a turn, slides over their range or +-1 m)
    when there are at most two, else 4000 random poses."""
    vary = _inertia_coordinates(m)
    spans = []
    for k in vary:
        j = int(np.flatnonzero(m.jnt_qposadr == k)[0])
        if m.jnt_limited[j]:
            spans.append(tuple(m.jnt_range[j]))
        elif int(m.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_HINGE):
            spans.append((-np.pi, np.pi))
        else:
            spans.append((-1.0, 1.0))
    if len(vary) <= 2:
        grids = [np.linspace(lo, hi, 73) for lo, hi in spans]
        mesh = np.meshgrid(*grids, indexing="ij")
        values = np.column_stack([x.ravel() for x in mesh]) if vary else np.zeros((1, 0))
    else:
        rng = np.random.default_rng(0)
        values = np.column_stack([rng.uniform(lo, hi, 4000) for lo, hi in spans])
    q = np.zeros((values.shape[0], m.nq))
    q[:, vary] = values
    return 1.0 / inverse_mass_diagonal(m, q)[:, dofs].max(axis=0)


def _file_stamp(path: str | None) -> tuple[int, int]:
    """(mtime_ns, size) of the model file: a file edited in place gets a new cache entry."""
    from pathlib import Path

    from ..model import lamp_model_path

    st = Path(path if path is not None else lamp_model_path()).stat()
    return st.st_mtime_ns, st.st_size


@functools.lru_cache(maxsize=32)
def _cached_min_inertia(path: str | None, stamp: tuple, dofs: tuple[int, ...]) -> np.ndarray:
    """min_effective_inertia of the model at path (73^2 poses: 35 ms, every build_nlp)."""
    return min_effective_inertia(load_model(path), list(dofs))


def resolution_ctrl_bounds(problem: Problem, kin: Kinematics, m: mujoco.MjModel) -> np.ndarray:
    """Upper bound on each spring-like control so that omega * h <= max_stiffness_omega_h
    (actuators whose force does not fall with their length are left alone)."""
    upper = np.array(problem.ctrl_upper, float)
    k_per_ctrl = stiffness_per_ctrl(m)  # joint stiffness per unit ctrl, N.m/rad
    springs = np.flatnonzero(k_per_ctrl > 0)
    if problem.max_stiffness_omega_h is None or not springs.size:
        return upper
    dofs = tuple(int(m.jnt_dofadr[m.actuator_trnid[j, 0]]) for j in springs)
    inertia = _cached_min_inertia(problem.model_path, _file_stamp(problem.model_path), dofs)
    for i, j in enumerate(springs):
        k_max = inertia[i] * (problem.max_stiffness_omega_h / problem.h) ** 2
        upper[j] = min(upper[j], k_max / k_per_ctrl[j])
    return upper


def _constraints(problem, m, sym, kin, tr, lay, p: Points, ctrl_hi: np.ndarray) -> _Constraints:
    g, lo, hi, labels, dyn = [], [], [], [], []
    ctrl_lo = np.array(problem.ctrl_lower, float)
    dof = joint_names(m)

    def add(name, expr, lower, upper, rows, cols, is_dyn=False):
        n_r, n_c = expr.shape
        g.append(ca.vec(expr))
        lo.append(np.broadcast_to(lower, (n_c, n_r)).ravel())
        hi.append(np.broadcast_to(upper, (n_c, n_r)).ravel())
        labels.extend(f"{name}[{rows[r]}] at {cols[c]}" for c in range(n_c) for r in range(n_r))
        dyn.extend([is_dyn] * (n_r * n_c))

    intervals = [f"interval {i}" for i in range(lay.partitions)]
    pts = [f"t={t:.6g}s" for t in lay.t]
    for name, expr in tr.defects(lay, p):
        add(name, expr, 0.0, 0.0, dof, intervals)

    idx = np.flatnonzero(lay.dynamics)
    z = ca.vertcat(p.q, p.v, p.a, p.ctrl)[:, idx.tolist()]
    if problem.backend == "mujoco":
        residual = MujocoResidual(
            "mujoco_residual", m, idx.size, second_order=hessian_kind(problem) == "exact"
        )
        _KEEP_ALIVE.append(residual)
        r = residual(z)
    else:
        r = sym.residual.map(idx.size)(z)
    add("dynamics", r, 0.0, 0.0, dof, [pts[i] for i in idx], is_dyn=True)

    n = lay.npts
    add("initial pose", p.q[:, 0] - ca.DM(problem.initial_qpos), 0.0, 0.0, dof, ["t=0"])
    add("final pose", p.q[:, n - 1] - ca.DM(problem.final_qpos), 0.0, 0.0, dof, [pts[-1]])
    for k in problem.keyframes:
        xk = tr.interpolate(lay, p, k.t)[k.order]  # qpos (order 0) or qvel (order 1)
        rows = ca.DM(np.array(k.rows))
        add(
            f"{'keyframe' if k.order == 0 else 'velocity'} {k.label}",
            rows @ xk - ca.DM(k.values),
            0.0,
            0.0,
            [str(i) for i in range(len(k.values))],
            [f"t={k.t:.6g}s"],
        )

    moving = list(kin.moving_sites)
    if problem.floor and moving:
        inner = list(range(1, n - 1))
        sites = kin.site_positions.map(len(inner))(p.q[:, inner])  # (3, nsite * len(inner))
        z_sites = ca.reshape(sites[2, :], m.nsite, len(inner))[moving, :]
        names = [kin.site_names[s] for s in moving]
        add("floor z", z_sites, 0.0, np.inf, names, [pts[i] for i in inner])

    limited = [
        j
        for j in range(m.njnt)
        if m.jnt_limited[j]
        and int(m.jnt_type[j])
        in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    ]
    if limited:  # the model's joint ranges hold at every point (MuJoCo enforces them in replay)
        adr = [int(m.jnt_qposadr[j]) for j in limited]
        add(
            "joint range",
            p.q[adr, :],
            m.jnt_range[limited, 0],
            m.jnt_range[limited, 1],
            [dof[a] for a in adr],
            pts,
        )

    hull = tr.ctrl_hull(lay, p) if problem.bound_ctrl_interpolant else []
    finite = [j for j in range(m.nu) if np.isfinite(ctrl_lo[j]) or np.isfinite(ctrl_hi[j])]
    for expr in hull:
        if finite:
            add(
                "ctrl interpolant",
                expr[finite, :],
                ctrl_lo[finite],
                ctrl_hi[finite],
                [actuator_names(m)[j] for j in finite],
                intervals,
            )

    coords = coordinates(m)
    if problem.max_angle_step is not None and coords.is_angle.any():
        a = coords.angle_rows()  # the lamp's absolute angles; a generic model's hinges
        w_max = problem.max_angle_step / problem.h
        add(
            "angular speed",
            ca.DM(a) @ p.v,
            -w_max,
            w_max,
            [c for c, is_a in zip(coords.names, coords.is_angle, strict=True) if is_a],
            pts,
        )

    return _Constraints(
        ca.vertcat(*g), np.concatenate(lo), np.concatenate(hi), tuple(labels), np.array(dyn, bool)
    )


_KEEP_ALIVE: list = []  # CasADi callbacks must outlive the solvers that call them


@contextlib.contextmanager
def _interruptible() -> Iterator[list]:
    """Record SIGINT during the solve: CasADi catches the KeyboardInterrupt and IPOPT returns
    an ordinary failure, which must not be mistaken for a result."""
    hits: list[bool] = []
    if threading.current_thread() is not threading.main_thread():
        yield hits
        return

    def handler(signum, frame):
        hits.append(True)
        STOP.set()  # MuJoCo callbacks return NaN from now on (no traceback from CasADi)
        raise KeyboardInterrupt

    STOP.clear()
    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield hits
    finally:
        signal.signal(signal.SIGINT, previous)
        STOP.clear()


def check_model(m: mujoco.MjModel, backend: str) -> SymbolicModel | None:
    """Refuse what the transcription does not model; the symbolic backend's model if asked."""
    check_joints(m)
    if m.neq:
        raise ValueError(
            f"the model has {m.neq} equality constraint(s); they are not modelled (contact-free, "
            "constraint-free trajectory optimisation): remove them or express them as joints"
        )
    if np.any(m.dof_frictionloss > 0):
        raise ValueError("joint frictionloss (dry friction) is not modelled; set it to 0")
    if backend != "symbolic":
        return None
    try:
        return symbolic_model(planar_chain(m))
    except ValueError as exc:
        raise ValueError(
            f"the symbolic backend derives planar chains only ({exc}); use backend 'mujoco'"
        ) from None


def check_problem(problem: Problem, m: mujoco.MjModel, kin: Kinematics) -> None:
    """Refuse a problem the model cannot carry out, before any solving; one-line messages."""
    if len(problem.initial_qpos) != m.nq or len(problem.ctrl_lower) != m.nu:
        raise ValueError(
            f"the problem needs {len(problem.initial_qpos)} coordinates and "
            f"{len(problem.ctrl_lower)} actuators; the model has nq={m.nq} (joints: "
            f"{', '.join(joint_names(m)) or 'none'}) and nu={m.nu} (actuators: "
            f"{', '.join(actuator_names(m)) or 'none'})"
        )
    if not m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL):
        names = actuator_names(m)
        for a in np.flatnonzero(m.actuator_ctrllimited):
            lo, hi = m.actuator_ctrlrange[a]
            if problem.ctrl_lower[a] < lo - 1e-12 or problem.ctrl_upper[a] > hi + 1e-12:
                raise ValueError(
                    f"control bounds of actuator '{names[a]}' "
                    f"[{problem.ctrl_lower[a]:g}, {problem.ctrl_upper[a]:g}] exceed its "
                    f"ctrlrange [{lo:g}, {hi:g}], which MuJoCo enforces (clampctrl): a plan "
                    "outside it could not be replayed; accepted: bounds within the ctrlrange"
                )
    poses = [
        (0.0, np.eye(m.nq), np.array(problem.initial_qpos), "initial pose"),
        (problem.duration, np.eye(m.nq), np.array(problem.final_qpos), "final pose"),
    ]
    poses += [
        (k.t, np.array(k.rows), np.array(k.values), f"keyframe '{k.label}'")
        for k in problem.keyframes
        if k.order == 0
    ]
    velocities = [
        (k.t, np.array(k.rows), np.array(k.values), f"velocity '{k.label}'")
        for k in problem.keyframes
        if k.order == 1
    ]
    for i, (t, rows, values, label) in enumerate(velocities):
        same = [(r, v, lab) for (t2, r, v, lab) in velocities[:i] if abs(t2 - t) < 1e-9]
        if same:
            a = np.vstack([rows] + [r for r, _, _ in same])
            b = np.concatenate([values] + [v for _, v, _ in same])
            x = np.linalg.lstsq(a, b, rcond=None)[0]
            if np.abs(a @ x - b).max() > 1e-9:
                raise ValueError(
                    f"{label} at t = {t:g} s contradicts "
                    f"{', '.join(lab for _, _, lab in same)} at the same time"
                )
    for i, (t, rows, values, label) in enumerate(poses):
        same = [(r, v, lab) for (t2, r, v, lab) in poses[:i] if abs(t2 - t) < 1e-9]
        a = np.vstack([rows] + [r for r, _, _ in same])
        b = np.concatenate([values] + [v for _, v, _ in same])
        x = np.linalg.lstsq(a, b, rcond=None)[0]
        if same and np.abs(a @ x - b).max() > 1e-9:
            raise ValueError(
                f"{label} at t = {t:g} s contradicts "
                f"{', '.join(lab for _, _, lab in same)} at the same time"
            )
        moving = list(kin.moving_sites)
        if problem.floor and moving and np.linalg.matrix_rank(a) == m.nq:  # whole pose fixed
            z = np.array(kin.site_positions(x))[2, moving]
            if z.size and z.min() < -1e-9:
                site = kin.site_names[moving[int(np.argmin(z))]]
                raise ValueError(
                    f"the {label} at t = {t:g} s puts site '{site}' at "
                    f"z = {z.min():.4g} m, below the floor (z >= 0)"
                )


@dataclass(frozen=True, eq=False)
class Nlp:
    """The transcribed problem: min f(w) s.t. lbg <= g(w) <= ubg, lbx <= w <= ubx (CasADi MX)."""

    w: ca.MX
    f: ca.MX
    g: ca.MX
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    x0: np.ndarray
    labels: tuple[str, ...]
    dynamics: np.ndarray  # bool mask of the equation-of-motion rows of g
    points: Points  # q, v, a, ctrl as expressions of w
    layout: object
    model: mujoco.MjModel
    kinematics: Kinematics
    symbolic: SymbolicModel | None  # the symbolic backend's dynamics (None for mujoco)


def build_nlp(problem: Problem, *, warm: Solution | None = None) -> Nlp:
    """Transcribe the problem (checked first) into an NLP with its starting point."""
    m = load_model(problem.model_path)
    sym = check_model(m, problem.backend)
    kin = kinematics(m)
    check_problem(problem, m, kin)
    tr = get_transcription(problem.transcription)
    lay = tr.layout(problem.duration, problem.partitions)
    dec = tr.decision(lay, m.nq, m.nu)
    p = dec.points
    ctrl_upper = resolution_ctrl_bounds(problem, kin, m)
    cons = _constraints(problem, m, sym, kin, tr, lay, p, ctrl_upper)
    f = objective_expression(problem, kin, lay, p)

    # Bounds on the decision vector: only the controls are bounded.
    lbx, ubx = np.full(dec.w.numel(), -np.inf), np.full(dec.w.numel(), np.inf)
    offset = 0
    for b in dec.blocks:
        size = (m.nu if b == "ctrl" else m.nq) * lay.npts
        if b == "ctrl":
            lbx[offset : offset + size] = np.tile(problem.ctrl_lower, lay.npts)
            ubx[offset : offset + size] = np.tile(ctrl_upper, lay.npts)
        offset += size

    start_points = (
        warm_start(warm, lay.t)
        if warm is not None
        else initial_guess(problem, lay.t, kin, problem.guess)
    )
    x0 = np.clip(tr.pack(lay, start_points), lbx, ubx)
    return Nlp(
        dec.w,
        f,
        cons.g,
        lbx,
        ubx,
        cons.lower,
        cons.upper,
        x0,
        cons.labels,
        cons.dynamics,
        p,
        lay,
        m,
        kin,
        sym,
    )


def solve(problem: Problem, *, verbose: bool = False, warm: Solution | None = None) -> Solution:
    """Solve the problem; never raises on a solver failure (the status says so).

    warm: an earlier solution to start from (resampled onto this mesh; with the same
    transcription and mesh its IPOPT multipliers are reused too), else problem.guess.

    Raises ValueError for a problem the model cannot carry out, and KeyboardInterrupt when
    interrupted (SIGINT) so that no partial result is mistaken for an answer.
    """
    nlp = build_nlp(problem, warm=warm)
    kin, lay, p = nlp.kinematics, nlp.layout, nlp.points
    lbx, ubx, x0 = nlp.lbx, nlp.ubx, nlp.x0
    duals = {}
    if (
        warm is not None
        and warm.nlp is not None
        and warm.nlp["lam_g"].size == nlp.lbg.size
        and warm.nlp["x"].size == x0.size
        and warm.problem.transcription == problem.transcription
    ):
        x0 = np.clip(warm.nlp["x"], lbx, ubx)
        if warm.success:  # multipliers of an unconverged point would mislead the barrier
            duals = {"lam_x0": warm.nlp["lam_x"], "lam_g0": warm.nlp["lam_g"]}
    opts = {
        "ipopt.max_iter": problem.max_iter,
        "ipopt.tol": problem.tol,
        "ipopt.constr_viol_tol": min(problem.tol, 1e-6),
        "ipopt.print_level": 5 if verbose else 0,
        "ipopt.sb": "yes",
        "print_time": False,
        "ipopt.hessian_approximation": hessian_kind(problem),
    }
    if duals:  # a converged point with its multipliers: start near the central path's end
        opts.update(
            {
                "ipopt.warm_start_init_point": "yes",
                "ipopt.mu_init": 1e-7,
                "ipopt.warm_start_bound_push": 1e-9,
                "ipopt.warm_start_mult_bound_push": 1e-9,
                "ipopt.warm_start_slack_bound_push": 1e-9,
            }
        )
    opts.update({f"ipopt.{k}": v for k, v in problem.ipopt_options.items()})
    solver = ca.nlpsol("stc", "ipopt", {"x": nlp.w, "f": nlp.f, "g": nlp.g}, opts)
    start = time.perf_counter()
    with _interruptible() as interrupted:
        res = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=nlp.lbg, ubg=nlp.ubg, **duals)
    if interrupted:
        raise KeyboardInterrupt("solve interrupted")
    seconds = time.perf_counter() - start
    stats = solver.stats()

    w = np.array(res["x"]).ravel()
    node_sum = node_sum_expression(problem, kin, lay, p)
    unpack = ca.Function("unpack", [nlp.w], [p.q, p.v, p.a, p.ctrl, nlp.g, node_sum])
    q, v, a, ctrl, g, node_sum = (np.array(x) for x in unpack(w))
    g = g.ravel()
    viol_g = np.maximum(nlp.lbg - g, g - nlp.ubg).clip(min=0)
    viol_x = np.maximum(lbx - w, w - ubx).clip(min=0)
    worst = int(np.argmax(viol_g)) if viol_g.size else 0
    violation = float(max(viol_g.max(initial=0), viol_x.max(initial=0)))
    worst_label = (
        nlp.labels[worst]
        if viol_g.size and viol_g[worst] >= viol_x.max(initial=0)
        else "control bounds"
    )
    ipopt_status = str(stats.get("return_status", "unknown"))
    status, message = classify(ipopt_status, violation)
    objective = float(res["f"])
    if not math.isfinite(objective):
        status, message = "failed", "objective is not finite at the returned point"
    return Solution(
        problem=problem,
        status=status,
        ipopt_status=ipopt_status,
        message=message,
        iterations=int(stats.get("iter_count", -1)),
        objective=objective,
        max_constraint_violation=violation,
        worst_constraint=worst_label,
        max_dynamics_residual=float(np.abs(g[nlp.dynamics]).max(initial=0)),
        solve_seconds=seconds,
        objective_node_sum=float(node_sum.item()),
        nlp={
            "x": w,
            "lam_x": np.array(res["lam_x"]).ravel(),
            "lam_g": np.array(res["lam_g"]).ravel(),
        },
        trajectory=Trajectory(
            t=lay.t.copy(),
            qpos=q.T,
            qvel=v.T,
            qacc=a.T,
            ctrl=ctrl.T,
            is_node=lay.is_node.copy(),
            dynamics_enforced=lay.dynamics.copy(),
        ),
    )
