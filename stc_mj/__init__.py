"""Spacetime constraints with MuJoCo: plan motions of any hinge/slide MJCF model by direct
collocation (MuJoCo's inverse dynamics in a CasADi NLP solved by IPOPT), and judge them by
MuJoCo's forward simulation.

    import stc_mj
    sol = stc_mj.solve(stc_mj.get_example("MPA1a"))
    print(sol, stc_mj.validate(sol))
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

# Public name -> the module that defines it. Resolved on first use (PEP 562), so that
# `import stc_mj` and the command line start without loading MuJoCo and CasADi up front.
_EXPORTS = {
    "Keyframe": ".problem",
    "Model": ".model",
    "Problem": ".problem",
    "Reference": ".validation",
    "ReplayIntegrator": ".outcome",
    "Scenario": ".options",
    "Solution": ".solution",
    "SolveOptions": ".options",
    "Status": ".outcome",
    "Thresholds": ".validation",
    "Trajectory": ".solution",
    "Validation": ".validation",
    "Verdict": ".outcome",
    "assert_paths_close": ".testing",
    "assert_realisable": ".testing",
    "example_problem": ".thesis.examples",
    "examples": ".thesis.examples",
    "get_example": ".thesis.examples",
    "lamp_model_path": ".model",
    "load_model": ".model",
    "load_run": ".runs",
    "load_scenario": ".scenario",
    "report_html": ".viewer.report",
    "run_figures": ".viewer.plots",
    "save_run": ".runs",
    "solve": ".nlp.solve",
    "unpowered_reference": ".validation",
    "validate": ".validation",
}

if TYPE_CHECKING:
    from .model import Model, lamp_model_path, load_model
    from .nlp.solve import solve
    from .options import Scenario, SolveOptions
    from .outcome import ReplayIntegrator, Status, Verdict
    from .problem import Keyframe, Problem
    from .runs import load_run, save_run
    from .scenario import load_scenario
    from .solution import Solution, Trajectory
    from .testing import assert_paths_close, assert_realisable
    from .thesis.examples import example_problem, examples, get_example
    from .validation import Reference, Thresholds, Validation, unpowered_reference, validate
    from .viewer.plots import run_figures
    from .viewer.report import report_html


def __getattr__(name: str) -> Any:
    """Resolve a public name (or a subpackage such as stc_mj.validation) on first use."""
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    elif not name.startswith("_"):
        try:
            value = importlib.import_module(f".{name}", __name__)
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{name}":
                raise  # the submodule exists but needs something missing: say so
            raise AttributeError(f"module 'stc_mj' has no attribute '{name}'") from None
    else:
        raise AttributeError(f"module 'stc_mj' has no attribute '{name}'")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


__version__ = "0.2.0"

__all__ = [
    "Keyframe",
    "Model",
    "Problem",
    "Reference",
    "ReplayIntegrator",
    "Scenario",
    "Solution",
    "SolveOptions",
    "Status",
    "Thresholds",
    "Trajectory",
    "Validation",
    "Verdict",
    "assert_paths_close",
    "assert_realisable",
    "example_problem",
    "examples",
    "get_example",
    "lamp_model_path",
    "load_model",
    "load_run",
    "load_scenario",
    "report_html",
    "run_figures",
    "save_run",
    "solve",
    "unpowered_reference",
    "validate",
]
