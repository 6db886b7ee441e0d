"""Checks before solving: what the transcription cannot model, and problems the model cannot
carry out. Every refusal is one line naming the field, what is accepted and what was given."""

from __future__ import annotations

import os

import mujoco
import numpy as np

from ..contacts import contacts_disabled
from ..dynamics.kinematics import Kinematics, check_joints
from ..dynamics.planar import planar_chain
from ..dynamics.symbolic import SymbolicModel, symbolic_model
from ..model import Model, actuator_names, is_hinge, joint_names, limited_joints
from ..options import SolveOptions
from ..phases import phase_nodes
from ..problem import Problem
from ..transcription import get_transcription


def check_model(model: Model, backend: str) -> SymbolicModel | None:
    """Refuse what the transcription does not model; the symbolic backend's model if asked."""
    m = model.mj
    check_joints(m)
    if m.neq:
        raise ValueError(
            f"the model has {m.neq} equality constraint(s); they are not modelled (contact-free, "
            "constraint-free trajectory optimisation): remove them or express them as joints"
        )
    if np.any(m.dof_frictionloss > 0):
        dof = int(np.flatnonzero(m.dof_frictionloss > 0)[0])
        name = model.joint_names[int(m.dof_jntid[dof])]
        raise ValueError(
            f"joint '{name}' has frictionloss {m.dof_frictionloss[dof]:g} (dry friction), which "
            "is not modelled; accepted: frictionloss 0"
        )
    _check_tendons(model)
    _check_actuators(model)
    if backend != "symbolic":
        return None
    try:
        return symbolic_model(planar_chain(m))
    except ValueError as exc:
        raise ValueError(
            f"the symbolic backend derives planar chains only ({exc}); use backend 'mujoco'"
        ) from None


def _check_tendons(model: Model) -> None:
    """A limited tendon is a constraint MuJoCo enforces in the replay that the plan would not
    bound: refuse it by name."""
    m = model.written
    for t in np.flatnonzero(m.tendon_limited):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_TENDON, int(t)) or f"#{t}"
        lo, hi = m.tendon_range[t]
        raise ValueError(
            f"tendon '{name}' has a length range [{lo:g}, {hi:g}] m that MuJoCo enforces in the "
            "replay but the plan does not bound; accepted: tendons without a range "
            '(limited="false")'
        )


def _check_actuators(model: Model) -> None:
    """Actuators the residual cannot model: activation dynamics (filters, muscles), and
    force limits MuJoCo applies in the replay but the plan does not bound."""
    from ..dynamics.inverse import check_affine_in_ctrl

    m = model.written
    check_affine_in_ctrl(m)
    for a in np.flatnonzero(m.actuator_forcelimited):
        lo, hi = m.actuator_forcerange[a]
        raise ValueError(
            f"actuator '{model.actuator_names[a]}' is forcelimited (forcerange [{lo:g}, "
            f"{hi:g}]): MuJoCo clamps its force in the replay, the plan does not; accepted: "
            "actuators without forcelimited (bound the control with ctrlrange instead)"
        )


def check_problem(problem: Problem, options: SolveOptions) -> None:
    """Refuse a problem the model cannot carry out, before any solving; one-line messages."""
    m, kin = problem.model.mj, problem.model.kinematics
    if len(problem.initial_qpos) != m.nq or len(problem.ctrl_lower) != m.nu:
        raise ValueError(
            f"the problem needs {len(problem.initial_qpos)} coordinates and "
            f"{len(problem.ctrl_lower)} actuators; the model has nq={m.nq} (joints: "
            f"{', '.join(joint_names(m)) or 'none'}) and nu={m.nu} (actuators: "
            f"{', '.join(actuator_names(m)) or 'none'})"
        )
    _check_ctrl_guess(problem, options)
    _check_ctrlrange(problem, m)
    _check_poses(problem, m, kin)
    if problem.phases:
        phase_nodes(problem.phases, problem.duration, options.partitions)
        _check_contact_judgeable(problem)


def _check_contact_judgeable(problem: Problem) -> None:
    """A contact plan is judged with MuJoCo's contacts on: refuse, before solving, a model
    whose MJCF switches them off (it could be planned but never judged)."""
    if contacts_disabled(problem.model.written):
        raise ValueError(
            'contact: the model disables MuJoCo\'s contacts (<option><flag contact="disable"/> '
            'or constraint="disable"), so a plan with contact phases could not be judged; '
            "enable them in the MJCF"
        )


def _check_ctrl_guess(problem: Problem, options: SolveOptions) -> None:
    if options.ctrl_guess is None:
        return
    if len(options.ctrl_guess) != len(problem.ctrl_lower):
        raise ValueError(
            f"ctrl_guess has {len(options.ctrl_guess)} entries; the model has "
            f"{len(problem.ctrl_lower)} actuators"
        )
    for i, (lo, hi, g) in enumerate(
        zip(problem.ctrl_lower, problem.ctrl_upper, options.ctrl_guess, strict=True)
    ):
        if not lo <= g <= hi:
            raise ValueError(f"ctrl_guess[{i}] = {g} is outside [{lo}, {hi}]")


def _check_ctrlrange(problem: Problem, m: mujoco.MjModel) -> None:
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


def _contradiction(label: str, t: float, same: list) -> ValueError:
    return ValueError(
        f"{label} at t = {t:g} s contradicts {', '.join(lab for _, _, lab in same)} at the "
        "same time"
    )


def _check_poses(problem: Problem, m: mujoco.MjModel, kin: Kinematics) -> None:
    """Poses, keyframes and velocities that contradict each other, or put a site below the
    floor."""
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
                raise _contradiction(label, t, same)
    for i, (t, rows, values, label) in enumerate(poses):
        same = [(r, v, lab) for (t2, r, v, lab) in poses[:i] if abs(t2 - t) < 1e-9]
        a = np.vstack([rows] + [r for r, _, _ in same])
        b = np.concatenate([values] + [v for _, v, _ in same])
        x = np.linalg.lstsq(a, b, rcond=None)[0]
        if same and np.abs(a @ x - b).max() > 1e-9:
            raise _contradiction(label, t, same)
        moving = list(kin.moving_sites)
        height = problem.contact.floor if problem.contact is not None else 0.0
        if problem.floor and moving and np.linalg.matrix_rank(a) == m.nq:  # whole pose fixed
            z = np.array(kin.site_positions(x))[2, moving]
            if z.size and z.min() < height - 1e-9:
                site = kin.site_names[moving[int(np.argmin(z))]]
                raise ValueError(
                    f"the {label} at t = {t:g} s puts site '{site}' at "
                    f"z = {z.min():.4g} m, below the floor (z >= {height:g} m)"
                )
        elif problem.floor and moving:  # a partial pose: the sites whose height it fixes
            _check_partial_floor(problem, m, kin, a, x, label, t, height)
        if np.linalg.matrix_rank(a) == m.nq:
            _check_range(problem, m, x, label, t)


def _check_partial_floor(problem, m, kin, a, x, label: str, t: float, height: float) -> None:
    """A keyframe that fixes only some coordinates still fixes the height of a site whose
    height depends on those alone (the lamp's base point on base_z): refuse it below the
    floor. Dependencies from MuJoCo's site Jacobians at two generic poses; a coordinate is
    fixed when the keyframe's rows determine it (it has no component in their null space)."""
    from .contact import generic_poses, site_jacobians

    null = np.linalg.svd(a)[2][np.linalg.matrix_rank(a) :].T  # (nq, k) null space basis
    fixed = np.abs(null).max(axis=1, initial=0.0) < 1e-9
    sites = list(kin.moving_sites)
    depends = np.zeros((m.nsite, m.nv), bool)
    for q in generic_poses(m, 2):
        for s, jac in zip(sites, site_jacobians(m, q, sites), strict=True):
            depends[s] |= np.abs(jac[2]) > 1e-12
    z = np.array(kin.site_positions(x))[2]
    for s in kin.moving_sites:
        if depends[s].any() and fixed[depends[s]].all() and z[s] < height - 1e-9:
            raise ValueError(
                f"the {label} at t = {t:g} s puts site '{kin.site_names[s]}' at z = "
                f"{z[s]:.4g} m whatever the other coordinates, below the floor (z >= {height:g} m)"
            )


def _check_range(problem: Problem, m: mujoco.MjModel, qpos: np.ndarray, label: str, t: float):
    """A fully fixed pose outside a limited joint's range can never be met: refuse it."""
    for j in limited_joints(m):
        k = int(m.jnt_qposadr[j])
        lo, hi = m.jnt_range[j]
        if not lo - 1e-9 <= qpos[k] <= hi + 1e-9:
            unit, f = ("deg", np.degrees) if is_hinge(m, j) else ("m", float)
            raise ValueError(
                f"the {label} at t = {t:g} s puts joint '{problem.model.joint_names[j]}' at "
                f"{f(qpos[k]):.4g} {unit}, outside its range [{f(lo):.4g}, {f(hi):.4g}] {unit}"
            )


# Peak memory of a solve (build, IPOPT's set-up, its first iterations), measured with
# ru_maxrss on 2 cores (CasADi 3.8, IPOPT with MUMPS): a fixed part, then per transcription
# point, with nz = nq + 2 nv + nu variables per point, about nz^2 (300 + 10 nz) bytes with the
# exact Hessian (its dense nz x nz blocks, their coloured derivatives and IPOPT's factor) and
# 100 nz^2 + 4000 nz bytes with L-BFGS. Measured per point: lamp (nz 17) 137 kB, a 10-link chain
# (nz 40) 1.2 MB, a 20-link chain (nz 80) 7.2 MB; lamp with L-BFGS 77 kB, 20-link 0.66 MB.
# The estimate adds a quarter for what the fit leaves out (thesis_fd: +20%).
MEMORY_BASE = 150e6  # bytes: Python, MuJoCo, CasADi, IPOPT before the NLP
MEMORY_MARGIN = 1.25


def memory_estimate(problem: Problem, options: SolveOptions) -> float:
    """Estimated peak memory of solving the problem with these options, bytes."""
    m = problem.model.mj
    nz = m.nq + 2 * m.nv + m.nu
    layout = get_transcription(options.transcription).layout(problem.duration, options.partitions)
    if options.hessian_approximation() == "exact":
        per_point = nz**2 * (300 + 10 * nz)
    else:
        per_point = 100 * nz**2 + 4000 * nz
    return MEMORY_BASE + MEMORY_MARGIN * layout.npts * per_point


def physical_memory() -> float | None:
    """This machine's memory in bytes (os.sysconf), None where it cannot be read."""
    try:
        return float(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(problem: Problem, options: SolveOptions) -> None:
    """Refuse, before building anything, a solve whose estimated memory exceeds the machine's:
    it would end in MemoryError, std::bad_alloc or the kernel's OOM killer instead."""
    total = physical_memory()
    need = memory_estimate(problem, options)
    if total is None or need <= total:
        return
    m = problem.model.mj
    raise ValueError(
        f"partitions = {options.partitions} would need about {need / 1e9:.3g} GB of memory "
        f"(estimated, {m.nq + 2 * m.nv + m.nu} variables per point, "
        f"{options.hessian_approximation()} Hessian); this machine has {total / 1e9:.3g} GB: "
        "use fewer partitions or hessian 'limited-memory'"
    )
