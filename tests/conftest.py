"""Shared fixtures: the packaged lamp, its symbolic twin, and solves reused across tests."""

from __future__ import annotations

import functools

import mujoco
import pytest

from stc_mj import example_problem, load_model, solve
from stc_mj.dynamics.planar import planar_chain
from stc_mj.dynamics.symbolic import symbolic_model


@pytest.fixture(scope="session")
def model() -> mujoco.MjModel:
    return load_model().mj


@pytest.fixture(scope="session")
def sym(model):
    return symbolic_model(planar_chain(model))


@functools.cache
def solved(name: str, transcription: str, backend: str, mode: str = "default", partitions=None):
    """One solve per configuration per test session (solves are deterministic)."""
    return solve(
        example_problem(
            name, transcription=transcription, backend=backend, mode=mode, partitions=partitions
        )
    )
