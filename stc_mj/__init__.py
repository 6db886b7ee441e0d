"""Spacetime constraints with MuJoCo: solve, validate and play back motions of a planar lamp."""

from .collocation import solve
from .examples import example_problem, examples, get_example
from .model import lamp_model_path, load_model
from .problem import Keyframe, Problem
from .solution import Solution, Trajectory, read_run, write_run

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
