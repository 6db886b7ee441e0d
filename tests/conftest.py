"""Shared fixtures: the packaged lamp, its symbolic twin, and solves reused across tests."""

from __future__ import annotations

import functools

import mujoco
import pytest

from stc_mj import example_problem, load_model, solve
from stc_mj.dynamics.planar import planar_chain
from stc_mj.dynamics.symbolic import symbolic_model


def pytest_configure(config) -> None:
    """Ctrl-C as Python sets it up, whatever the suite inherited: a shell without job control
    starts a background command with SIGINT ignored (`pytest &` in a script), and the signal
    tests, and the children they start, would then never see one (8 failures, measured)."""
    import signal

    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session")
def model() -> mujoco.MjModel:
    return load_model().mj


@pytest.fixture(scope="session")
def sym(model):
    return symbolic_model(planar_chain(model))


@functools.cache
def solved(
    name: str,
    transcription: str,
    backend: str,
    mode: str = "default",
    partitions=None,
    lower_bound: str | None = None,
    midpoint_ctrl: str | None = None,
):
    """One solve per configuration per test session (solves are deterministic). lower_bound
    "off" keeps an MPA example's powered local optimum (with "try" it is the unpowered flight,
    whose replay has no controls to sample); midpoint_ctrl overrides the default's "auto"."""
    scenario = example_problem(
        name, transcription=transcription, backend=backend, mode=mode, partitions=partitions
    )
    if lower_bound is not None:
        scenario = scenario.replace(lower_bound=lower_bound)
    if midpoint_ctrl is not None:
        scenario = scenario.replace(midpoint_ctrl=midpoint_ctrl)
    return solve(scenario)


def slow_after(values, keep: int = 1) -> list:
    """Parametrize values whose first `keep` run in the quick subset (`-m "not slow"`) and the
    rest only in the whole suite: one case of a family is enough to catch a break while
    editing; every case still runs in CI. A tuple is one case of several arguments."""

    def slow(v):
        return pytest.param(*(v if isinstance(v, tuple) else (v,)), marks=pytest.mark.slow)

    return [v if i < keep else slow(v) for i, v in enumerate(values)]
