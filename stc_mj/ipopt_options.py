"""The IPOPT options a scenario file, the command line or `SolveOptions.ipopt` may set.

A scenario is data: it must not load code or write files. IPOPT has options that do both
(`hsllib`, `pardisolib` and a linear solver other than MUMPS load shared libraries;
`output_file` and `option_file_name` write or read files), so only the numerical and algorithmic
options below are accepted, each with its type and range; anything else is refused by name with
the closest accepted option. `max_iter`, `tol` and `hessian_approximation` are SolveOptions
fields of their own (`max_iter`, `tol`, `hessian`).
"""

from __future__ import annotations

import difflib
import math
from typing import Any

_POSITIVE = (0.0, math.inf, False)  # (low, high, low included)
_FRACTION = (0.0, 1.0, False)
_NONNEGATIVE = (0.0, math.inf, True)

# name -> ("float", (low, high, low included)) | ("int", (low, high)) | ("choice", (values...))
ALLOWED: dict[str, tuple[str, tuple[Any, ...]]] = {
    # termination
    "acceptable_tol": ("float", _POSITIVE),
    "acceptable_iter": ("int", (0, 10**6)),
    "acceptable_constr_viol_tol": ("float", _POSITIVE),
    "acceptable_dual_inf_tol": ("float", _POSITIVE),
    "acceptable_compl_inf_tol": ("float", _POSITIVE),
    "acceptable_obj_change_tol": ("float", _NONNEGATIVE),
    "constr_viol_tol": ("float", _POSITIVE),
    "dual_inf_tol": ("float", _POSITIVE),
    "compl_inf_tol": ("float", _POSITIVE),
    "max_cpu_time": ("float", _POSITIVE),
    "max_wall_time": ("float", _POSITIVE),
    # barrier parameter
    "mu_init": ("float", _POSITIVE),
    "mu_min": ("float", _POSITIVE),
    "mu_max": ("float", _POSITIVE),
    "mu_target": ("float", _NONNEGATIVE),
    "mu_strategy": ("choice", ("monotone", "adaptive")),
    "mu_oracle": ("choice", ("probing", "loqo", "quality-function")),
    "barrier_tol_factor": ("float", _POSITIVE),
    "mu_linear_decrease_factor": ("float", _FRACTION),
    "mu_superlinear_decrease_power": ("float", (1.0, 2.0, False)),
    # initialisation and bounds
    "bound_push": ("float", _POSITIVE),
    "bound_frac": ("float", (0.0, 0.5, False)),
    "slack_bound_push": ("float", _POSITIVE),
    "slack_bound_frac": ("float", (0.0, 0.5, False)),
    "bound_relax_factor": ("float", _NONNEGATIVE),
    "honor_original_bounds": ("choice", ("yes", "no")),
    "constr_mult_init_max": ("float", _NONNEGATIVE),
    "warm_start_init_point": ("choice", ("yes", "no")),
    "warm_start_bound_push": ("float", _POSITIVE),
    "warm_start_bound_frac": ("float", (0.0, 0.5, False)),
    "warm_start_slack_bound_push": ("float", _POSITIVE),
    "warm_start_slack_bound_frac": ("float", (0.0, 0.5, False)),
    "warm_start_mult_bound_push": ("float", _POSITIVE),
    # scaling
    "nlp_scaling_method": ("choice", ("none", "gradient-based", "equilibration-based")),
    "nlp_scaling_max_gradient": ("float", _POSITIVE),
    "obj_scaling_factor": ("float", (-math.inf, math.inf, False)),
    # step computation and line search
    "linear_solver": ("choice", ("mumps",)),
    "mumps_mem_percent": ("int", (0, 10**4)),
    "mumps_pivtol": ("float", (0.0, 1.0, True)),
    "mumps_permuting_scaling": ("int", (0, 7)),  # MUMPS ICNTL(6); 0 skips the matching
    "mumps_scaling": ("int", (-2, 77)),  # MUMPS ICNTL(8)
    "mumps_pivot_order": ("int", (0, 7)),  # MUMPS ICNTL(7)
    "max_soc": ("int", (0, 1000)),
    "accept_every_trial_step": ("choice", ("yes", "no")),
    "alpha_for_y": ("choice", ("primal", "bound-mult", "min", "max", "full", "min-dual-infeas",
                                "safer-min-dual-infeas", "primal-and-full", "dual-and-full",
                                "acceptor")),
    "recalc_y": ("choice", ("yes", "no")),
    "fixed_variable_treatment": ("choice", ("make_parameter", "make_constraint",
                                            "relax_bounds")),
    "limited_memory_max_history": ("int", (0, 1000)),
    "expect_infeasible_problem": ("choice", ("yes", "no")),
    "start_with_resto": ("choice", ("yes", "no")),
    "watchdog_shortened_iter_trigger": ("int", (0, 10**6)),
    # output to the terminal only (no files)
    "print_level": ("int", (0, 12)),
}  # fmt: skip


def check_ipopt_option(name: str, value: Any, *, field: str = "solver.ipopt") -> Any:
    """The value, checked: a ValueError naming the option, what is accepted and what was given
    for anything else."""
    if name not in ALLOWED:
        close = difflib.get_close_matches(name, list(ALLOWED), n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        raise ValueError(
            f"{field}.{name}: not an accepted IPOPT option (a scenario may set only numerical "
            f"and algorithmic options, see stc_mj/ipopt_options.py; options that load "
            f"libraries or write files are refused){hint}"
        )
    kind, spec = ALLOWED[name]
    where = f"{field}.{name}"
    if kind == "choice":
        if value not in spec:
            raise ValueError(f"{where}: expected one of {', '.join(spec)}, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{where}: expected a number, got {value!r}")
    if kind == "int":
        low, high = spec
        if value != int(value) or not low <= value <= high:
            raise ValueError(f"{where}: expected an integer in [{low}, {high}], got {value!r}")
        return int(value)
    low, high, closed = spec
    ok = math.isfinite(value) and (low <= value if closed else low < value) and value < high
    if not ok:
        bracket = "[" if closed else "("
        raise ValueError(
            f"{where}: expected a number in {bracket}{low:g}, {high:g}), got {value!r}"
        )
    return float(value)
