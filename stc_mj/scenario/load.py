"""Reading a scenario: the TOML file, its top-level keys and tables, its model and solver
options, assembled into a Scenario (problem and options)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from ..ipopt_options import check_ipopt_option
from ..model import Model, load_model
from ..options import (
    BACKENDS,
    GUESSES,
    HESSIANS,
    LOWER_BOUNDS,
    MAX_PARTITIONS,
    MIDPOINT_CTRLS,
    TRANSCRIPTIONS,
    Scenario,
    SolveOptions,
)
from ..problem import PATH_TIMINGS, Problem
from ..thesis.examples import DURATION, MODES
from .contact import contact_fields
from .controls import control_fields
from .expect import read_expect
from .figure import figure_xml
from .path import path_fields, read_objective
from .poses import poses_and_keyframes
from .reader import ScenarioError, _Reader, resolve_model_path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

TOP = (
    "name",
    "model",
    "figure",
    "duration",
    "partitions",
    "objective",
    "transcription",
    "backend",
    "mode",
    "floor",
    "guess",
    "initial",
    "final",
    "keyframes",
    "stiffness",
    "controls",
    "resolution",
    "path",
    "solver",
    "expect",
    "contact",
    "phases",
    "rollout",
)
TABLES = {
    "rollout": ("ctrl",),
    "stiffness": ("lower", "upper", "guess"),
    "controls": ("lower", "upper", "guess"),
    "resolution": ("omega_h", "angle_step", "step"),
    "path": ("p1", "p2", "timing", "point", "samples"),
    "solver": (
        "max_iter",
        "tol",
        "hessian",
        "ipopt",
        "midpoint_ctrl",
        "ctrl_rate_weight",
        "lower_bound",
    ),
    "figure": (
        "lengths",
        "radii",
        "densities",
        "masses",
        "springs",
        "rest_angles",
        "stiffness_lower",
        "stiffness_upper",
        "limits",
        "feet",
        "foot_radius",
        "actuators",
        "motor_torque",
    ),
}


MAX_SCENARIO_BYTES = 10_000_000  # a scenario is text: even 100k path samples fit


def load_scenario(path: str | Path) -> Scenario:
    """Read and check a scenario file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"scenario file not found: {path}")
    if path.stat().st_size > MAX_SCENARIO_BYTES:
        raise ScenarioError(f"{path}: larger than {MAX_SCENARIO_BYTES} bytes; not a scenario")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ScenarioError(f"{path}: not a scenario: tables or arrays nested too deeply") from None
    return scenario_problem(data, source=str(path), base_dir=path.parent)


def _check_keys(r: _Reader, data: dict) -> None:
    """Refuse unknown top-level keys, and tables that are not tables or have unknown keys."""
    r.keys(data, TOP, "")
    for name, allowed in TABLES.items():
        if name in data:
            if not isinstance(data[name], dict):
                r.fail(name, "a table", data[name])
            r.keys(data[name], allowed, f"{name}.")


def _scenario_model(r: _Reader, data: dict, base_dir: Path | None) -> Model:
    """The scenario's model: its MJCF file, its [figure], or the packaged lamp."""
    if "model" in data and "figure" in data:
        raise ScenarioError(f"{r.source}: give either model (an MJCF file) or [figure], not both")
    try:
        if "figure" in data:
            model = load_model(figure_xml(r, data["figure"]))
        elif "model" in data:
            if not isinstance(data["model"], str):
                r.fail("model", "a path to an MJCF file", data["model"])
            model = load_model(resolve_model_path(data["model"], base_dir))
        else:
            model = load_model()
        model.coordinates  # noqa: B018  # refuses joints other than hinges and slides
        return model
    except (ValueError, FileNotFoundError) as exc:
        if isinstance(exc, ScenarioError):
            raise
        raise ScenarioError(f"{r.source}: model: {exc}") from None


def _partitions(r: _Reader, data: dict) -> int:
    partitions = data.get("partitions", 32)
    if (
        isinstance(partitions, bool)
        or not isinstance(partitions, int)
        or not (2 <= partitions <= MAX_PARTITIONS)
    ):
        r.fail("partitions", f"an integer in [2, {MAX_PARTITIONS}]", partitions)
    return partitions


def _rollout(r: _Reader, data: dict) -> tuple[tuple[float, ...], ...]:
    """[rollout] ctrl: the control schedule guess "rollout" simulates (rows t, u_1 .. u_nu)."""
    if "rollout" not in data:
        return ()
    table = data["rollout"]
    rows = table.get("ctrl") if isinstance(table, dict) else None
    if not isinstance(rows, list) or not rows or not all(isinstance(x, list) for x in rows):
        r.fail("rollout.ctrl", "rows [t, u_1, .., u_nu] (s, then one control per actuator)", rows)
    assert isinstance(rows, list)
    for i, row in enumerate(rows):
        for j, x in enumerate(row):
            r.number(x, f"rollout.ctrl[{i + 1}][{j + 1}]")
    if data.get("guess", "rollout") != "rollout":
        r.fail("guess", "'rollout' (or nothing) with a [rollout] table", data["guess"])
    return tuple(tuple(float(x) for x in row) for row in rows)


def _solver(r: _Reader, solver: dict, mode: str) -> dict[str, Any]:
    """SolveOptions fields max_iter, tol, ipopt, midpoint_ctrl and ctrl_rate_weight of the
    [solver] table (hessian: later)."""
    max_iter = solver.get("max_iter", 1000)
    if isinstance(max_iter, bool) or not isinstance(max_iter, int) or not 1 <= max_iter <= 100000:
        r.fail("solver.max_iter", "an integer in [1, 100000]", max_iter)
    tol = r.number(solver.get("tol", 1e-6), "solver.tol", positive=True)
    ipopt = solver.get("ipopt", {})
    if not isinstance(ipopt, dict):
        r.fail("solver.ipopt", "a table of IPOPT options", ipopt)
    try:  # the allow-list: a scenario never loads a library or writes a file through IPOPT
        checked = [(k, check_ipopt_option(k, v, field="solver.ipopt")) for k, v in ipopt.items()]
    except ValueError as exc:
        raise ScenarioError(f"{r.source}: {exc}") from None
    default = "off" if mode == "thesis" else "try"  # the thesis's NLP as published, as examples
    bound = r.choice(solver.get("lower_bound", default), "solver.lower_bound", LOWER_BOUNDS)
    midpoint = r.choice(solver.get("midpoint_ctrl", "auto"), "solver.midpoint_ctrl", MIDPOINT_CTRLS)
    rate = solver.get("ctrl_rate_weight")  # absent: chosen by the solve (nlp/needed.py)
    if rate is not None:
        rate = r.number(rate, "solver.ctrl_rate_weight")
        if not 0 <= rate <= 1e6:
            r.fail("solver.ctrl_rate_weight", "a number in [0, 1e6]", rate)
    return {
        "max_iter": max_iter,
        "tol": tol,
        "ipopt": tuple(checked),
        "midpoint_ctrl": midpoint,
        "ctrl_rate_weight": rate,
        "lower_bound": bound,
    }


def _resolution_step(r: _Reader, data: dict, fields: dict, h: float) -> float | None:
    """[resolution] step (s), the step omega_h and angle_step are stated for; by default the
    scenario's own mesh step (duration / partitions), kept when --partitions solves it on
    another mesh. None without resolution bounds."""
    if fields["max_stiffness_omega_h"] is None and fields["max_angle_step"] is None:
        return None
    step = data.get("resolution", {}).get("step")
    return h if step is None else r.number(step, "resolution.step", positive=True)


def _floor_and_name(r: _Reader, data: dict, default: bool) -> tuple[bool, str]:
    floor = data.get("floor", default)
    if not isinstance(floor, bool):
        r.fail("floor", "true or false", floor)
    name = data.get("name", Path(r.source).stem)
    if not isinstance(name, str):
        r.fail("name", "a string", name)
    return floor, name


def scenario_problem(
    data: dict, *, source: str = "scenario", base_dir: Path | None = None
) -> Scenario:
    """The Scenario (problem and options) of parsed TOML data; every error names the field."""
    r = _Reader(source)
    _check_keys(r, data)
    model = _scenario_model(r, data, base_dir)
    mode = r.choice(data.get("mode", "default"), "mode", MODES)
    fields = control_fields(r, data, model, mode)
    duration = r.number(data.get("duration", DURATION), "duration", positive=True)
    partitions = _partitions(r, data)
    fields["resolution_step"] = _resolution_step(r, data, fields, duration / partitions)
    poses, keyframes = poses_and_keyframes(r, data, model.coordinates, duration)
    path = data.get("path", {})
    path_kw = path_fields(r, path)
    solver = data.get("solver", {})
    solver_kw = _solver(r, solver, mode)  # SolveOptions sorts the IPOPT options
    floor, name = _floor_and_name(r, data, model.is_planar_chain or "contact" in data)
    ctrl_guess = fields.pop("ctrl_guess")
    rollout_ctrl = _rollout(r, data)
    default_guess = "rollout" if rollout_ctrl else "auto"
    try:
        problem = Problem(
            model=model,
            duration=duration,
            initial_qpos=poses[0],
            final_qpos=poses[1],
            keyframes=tuple(keyframes),
            name=name,
            objective=read_objective(r, data.get("objective", "power")),
            mode=mode,
            floor=floor,
            **path_kw,
            path_timing=r.choice(path.get("timing", "arc_length"), "path.timing", PATH_TIMINGS),
            **fields,
            **contact_fields(r, data),
        )
        options = SolveOptions(
            partitions=partitions,
            transcription=r.choice(
                data.get("transcription", "hermite_simpson"), "transcription", TRANSCRIPTIONS
            ),
            backend=r.choice(data.get("backend", "mujoco"), "backend", BACKENDS),
            hessian=r.choice(solver.get("hessian", "auto"), "solver.hessian", HESSIANS),
            guess=r.choice(data.get("guess", default_guess), "guess", GUESSES),
            ctrl_guess=ctrl_guess,
            rollout_ctrl=rollout_ctrl,
            **solver_kw,
        )
        return Scenario(problem, options, read_expect(r, data.get("expect")))
    except ScenarioError:
        raise
    except ValueError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
