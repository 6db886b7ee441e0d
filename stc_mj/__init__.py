"""Spacetime constraints with MuJoCo: plan motions of any hinge/slide MJCF model by direct
collocation (MuJoCo's inverse dynamics in a CasADi NLP solved by IPOPT), and judge them by
MuJoCo's forward simulation.

    import stc_mj
    sol = stc_mj.solve(stc_mj.get_example("MPA1a"))
    print(sol, stc_mj.validate(sol))
"""

from .model import Model, lamp_model_path, load_model
from .nlp.solve import solve
from .options import Scenario, SolveOptions
from .outcome import ReplayIntegrator, Status, Verdict
from .problem import Keyframe, Problem
from .runs import load_run, save_run
from .scenario import load_scenario
from .solution import Solution, Trajectory
from .thesis.examples import example_problem, examples, get_example
from .validation import Reference, Thresholds, Validation, unpowered_reference, validate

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
    "example_problem",
    "examples",
    "get_example",
    "lamp_model_path",
    "load_model",
    "load_run",
    "load_scenario",
    "save_run",
    "solve",
    "unpowered_reference",
    "validate",
]
