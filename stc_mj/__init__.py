"""Spacetime constraints with MuJoCo: solve, validate and play back motions of a planar lamp."""

from .model import lamp_model_path, load_model
from .nlp.solve import solve
from .problem import Keyframe, Problem
from .solution import Solution, Trajectory, read_run, write_run
from .thesis.examples import example_problem, examples, get_example

__version__ = "0.1.0"

__all__ = [
    "Keyframe",
    "Problem",
    "Solution",
    "Trajectory",
    "example_problem",
    "examples",
    "get_example",
    "lamp_model_path",
    "load_model",
    "read_run",
    "solve",
    "write_run",
]
