"""The lamp problem (default mode, power objective) in Drake's DirectCollocation, for bench.py.

Drake parses the packaged MJCF (bodies, inertias, joints and gravity agree with MuJoCo's; it
ignores sites and the `general` spring actuators), so the plant gets two joint torque actuators
on joint2 / joint3 and the springs become constraints: at every knot u_j = -k_j theta_j (N.m)
with the stiffness k_j (N.m/rad) an extra decision variable bounded as in stc_mj (0..resolution
bound). Also as in stc_mj: fixed initial and final poses, free end velocities, every site's
z >= 0 m at the interior knots, |absolute angular speed| <= angle_step / h (rad/s), objective
integral of P^2 (W^2.s) with P = sum_j u_j w_j. Drake's transcription differs from ours (cubic
Hermite states with first-order-hold inputs, dynamics at knots and collocation midpoints,
running cost summed at knots); its IPOPT uses Drake's defaults (limited-memory Hessian).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import numpy as np

LINK_LENGTHS_M = (0.4, 0.4, 0.15)  # the lamp's link lengths (stc_mj/data/luxo.xml)


def unavailable() -> str | None:
    """None when pydrake imports, else the reason."""
    try:
        import pydrake.all  # noqa: F401
    except Exception as exc:  # noqa: BLE001 - any import failure means "skip"
        return f"pydrake does not import: {type(exc).__name__}: {exc}"
    return None


def version() -> str:
    """Installed drake distribution version."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        return dist_version("drake")
    except PackageNotFoundError:
        return "unknown"


def solve_lamp(problem: Any, options: Any = None, *, tol: float | None = None) -> dict:
    """Transcribe and solve `problem` (an stc_mj Problem with its SolveOptions, or a Scenario
    such as `stc_mj.get_example(...)`; power objective) with Drake + IPOPT, on the options' mesh
    (partitions) with their max_iter and tol (`tol` overrides it).

    Returns solve_s (the Solve call, s), build_s (s), status, objective (Drake's cost),
    iterations (-1: Drake does not report IPOPT's count) and the max constraint violation at the
    result (mixed units, as stc_mj's).
    """
    from pydrake.all import (
        DirectCollocation,
        IpoptSolver,
        MultibodyPlant,
        Parser,
        PiecewisePolynomial,
        SolverOptions,
    )
    from pydrake.symbolic import sin

    from stc_mj.model import LAMP_SOURCE, lamp_model_path
    from stc_mj.nlp import resolution_ctrl_bounds
    from stc_mj.options import Scenario, SolveOptions

    if isinstance(problem, Scenario):
        options = options if options is not None else problem.options
        problem = problem.problem
    options = options if options is not None else SolveOptions()

    logging.getLogger("drake").setLevel(logging.ERROR)  # the MJCF parser's "unsupported" notes
    if problem.objective != "power" or problem.keyframes:
        raise ValueError("drake_lamp handles the power objective without keyframes only")
    build_start = time.perf_counter()
    plant = MultibodyPlant(0.0)
    model = problem.model
    if model.source == LAMP_SOURCE:
        Parser(plant).AddModels(str(lamp_model_path()))
    elif Path(model.source).suffix == ".xml" and Path(model.source).is_file():
        Parser(plant).AddModels(model.source)
    else:
        raise ValueError(f"drake_lamp parses an MJCF file; the model came from {model.source}")
    for name, joint in (("spring1", "joint2"), ("spring2", "joint3")):
        plant.AddJointActuator(name, plant.GetJointByName(joint))
    plant.Finalize()
    qi = [
        plant.GetJointByName(n).position_start()
        for n in ("base_x", "base_z", "q1", "joint2", "joint3")
    ]
    nq = plant.num_positions()
    vi = [nq + plant.GetJointByName(n).velocity_start() for n in ("q1", "joint2", "joint3")]
    context = plant.CreateDefaultContext()
    n_knots = options.partitions + 1
    h = problem.duration / options.partitions
    dircol = DirectCollocation(
        plant,
        context,
        num_time_samples=n_knots,
        minimum_time_step=h,
        maximum_time_step=h,
        input_port_index=plant.get_actuation_input_port().get_index(),
    )
    prog = dircol.prog()
    dircol.AddEqualTimeIntervalsConstraints()

    q0, qf = np.array(problem.initial_qpos), np.array(problem.final_qpos)
    x0_q = dircol.initial_state()[qi]
    xf_q = dircol.final_state()[qi]
    prog.AddBoundingBoxConstraint(q0, q0, x0_q)
    prog.AddBoundingBoxConstraint(qf, qf, xf_q)

    k_hi = resolution_ctrl_bounds(model, problem.ctrl_upper, problem.max_stiffness_omega_h, h)
    k_lo = np.array(problem.ctrl_lower, float)
    stiff = prog.NewContinuousVariables(2, n_knots, "k")
    w_max = problem.max_angle_step / h if problem.max_angle_step is not None else None
    for i in range(n_knots):
        x, u = dircol.state(i), dircol.input(i)
        prog.AddBoundingBoxConstraint(k_lo, k_hi, stiff[:, i])
        for j, qj in enumerate((qi[3], qi[4])):
            prog.AddConstraint(u[j] + stiff[j, i] * x[qj] == 0)
        if w_max is not None:
            w1, w2, w3 = x[vi[0]], x[vi[0]] + x[vi[1]], x[vi[0]] + x[vi[1]] + x[vi[2]]
            for w in (w1, w2, w3):
                prog.AddLinearConstraint(w, -w_max, w_max)
        if problem.floor and 0 < i < n_knots - 1:
            z = x[qi[1]]
            prog.AddLinearConstraint(z >= 0)
            angle = x[qi[2]]
            for j, length in enumerate(LINK_LENGTHS_M):
                if j:
                    angle = angle + x[qi[2 + j]]
                z = z + length * sin(angle)
                prog.AddConstraint(z >= 0)

    xs, us = dircol.state(), dircol.input()
    dircol.AddRunningCost((us[0] * xs[nq + qi[3]] + us[1] * xs[nq + qi[4]]) ** 2)

    t = np.linspace(0.0, problem.duration, n_knots)
    q_guess = q0[:, None] + (qf - q0)[:, None] * t[None, :] / problem.duration
    v_guess = np.repeat(((qf - q0) / problem.duration)[:, None], n_knots, axis=1)
    x_guess = np.zeros((plant.num_multibody_states(), n_knots))
    x_guess[qi] = q_guess
    x_guess[[nq + i for i in qi]] = v_guess
    dircol.SetInitialTrajectory(
        PiecewisePolynomial.FirstOrderHold(t, np.zeros((2, n_knots))),
        PiecewisePolynomial.FirstOrderHold(t, x_guess),
    )
    prog.SetInitialGuess(stiff, np.clip(np.zeros((2, n_knots)), k_lo[:, None], k_hi[:, None]))

    solver = IpoptSolver()
    opts = SolverOptions()
    opts.SetOption(solver.solver_id(), "tol", tol if tol is not None else options.tol)
    opts.SetOption(solver.solver_id(), "constr_viol_tol", min(options.tol, 1e-6))  # as stc_mj
    opts.SetOption(solver.solver_id(), "max_iter", options.max_iter)
    opts.SetOption(solver.solver_id(), "print_level", 0)
    build_s = time.perf_counter() - build_start
    start = time.perf_counter()
    result = solver.Solve(prog, None, opts)
    solve_s = time.perf_counter() - start
    details = result.get_solver_details()
    violation = 0.0
    for binding in prog.GetAllConstraints():
        val = np.atleast_1d(result.EvalBinding(binding))
        ev = binding.evaluator()
        worst = np.maximum(ev.lower_bound() - val, val - ev.upper_bound()).max(initial=0.0)
        violation = max(violation, float(worst))
    return {
        "solve_s": solve_s,
        "wall_s": solve_s + build_s,
        "build_s": build_s,
        "status": "success"
        if result.is_success()
        else f"failed ({details.ConvertStatusToString()})",
        "ipopt_status": details.ConvertStatusToString(),
        "objective": float(result.get_optimal_cost()),
        "iterations": -1,
        "max_violation": violation,
        "max_stiffness": float(np.max(result.GetSolution(stiff))),
        "n_decision_variables": int(prog.num_vars()),
    }
