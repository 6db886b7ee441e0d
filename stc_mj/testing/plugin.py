"""The pytest plugin of stc_mj (entry point `pytest11`: stc_mj = stc_mj.testing.plugin).

Fixture `stc_mj_solves` (session scope): a SolveCache, so that every test of a session that
asks for the same problem with the same options shares one solve (and one validation):

    def test_jump_is_realisable(stc_mj_solves):
        sol = stc_mj_solves.solve("motions/jump.toml")
        assert_realisable(stc_mj_solves.validate("motions/jump.toml"))

Nothing heavy is imported until a test uses the fixture.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pytest


class SolveCache:
    """Solutions and validations by (problem, options): each configuration solved once.

    solve(what, **options) and validate(what, **options) take a Scenario, a Problem, a
    scenario file (.toml path) or a thesis example's name (then options may also set mode);
    options are SolveOptions fields (partitions=16, transcription="trapezoidal", ...).
    `solves` counts the solves actually run.
    """

    def __init__(self) -> None:
        self._solutions: dict[Any, Any] = {}
        self._validations: dict[Any, Any] = {}
        self.solves = 0

    def scenario(self, what: Any, **options: Any):
        """The Scenario meant by what, with options applied."""
        from ..options import Scenario
        from ..problem import Problem

        if isinstance(what, Scenario):
            scenario = what
        elif isinstance(what, Problem):
            scenario = Scenario(what)
        elif isinstance(what, os.PathLike) or (isinstance(what, str) and what.endswith(".toml")):
            from ..scenario import load_scenario

            scenario = load_scenario(Path(what))
        elif isinstance(what, str):
            from ..thesis.examples import get_example

            mode = options.pop("mode", "default")
            scenario = get_example(what, mode=mode)
        else:
            raise TypeError(
                "expected a Scenario, a Problem, a scenario file or an example name, got "
                f"{type(what).__name__}"
            )
        return scenario.replace(**options) if options else scenario

    def solve(self, what: Any, **options: Any):
        """The Solution of what (solved on first request, then shared)."""
        from ..nlp.solve import solve

        s = self.scenario(what, **options)
        key = (s.problem, s.options)
        if key not in self._solutions:
            self._solutions[key] = solve(s)
            self.solves += 1
        return self._solutions[key]

    def validate(self, what: Any, **options: Any):
        """The Validation (default thresholds) of what's Solution, computed once."""
        from ..validation import validate

        s = self.scenario(what, **options)
        key = (s.problem, s.options)
        if key not in self._validations:
            self._validations[key] = validate(self.solve(s))
        return self._validations[key]


@pytest.fixture(scope="session")
def stc_mj_solves() -> SolveCache:
    """One SolveCache for the whole test session."""
    return SolveCache()
