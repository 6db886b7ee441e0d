"""The transcribed optimisation problem: build (build.py, one builder per constraint family in
constraints.py, checks.py, resolution.py), the IPOPT call (ipopt.py), Ctrl-C (interrupt.py) and
solve() (solve.py)."""

from .build import Nlp, build_nlp
from .checks import check_memory, check_model, check_problem, memory_estimate
from .ipopt import FEASIBILITY_TOL, classify
from .resolution import min_effective_inertia, resolution_ctrl_bounds
from .solve import solve

__all__ = [
    "FEASIBILITY_TOL",
    "Nlp",
    "build_nlp",
    "check_memory",
    "check_model",
    "check_problem",
    "classify",
    "memory_estimate",
    "min_effective_inertia",
    "resolution_ctrl_bounds",
    "solve",
]
