"""Scenario files (TOML): a problem written by a person, checked field by field at load.

    name = "my jump"             # free text
    model = "lamp.xml"           # optional; relative to this file; default the packaged lamp;
                                 # "pkg:dm_control/suite/acrobot.xml": a file inside an
                                 # installed Python package
    duration = 2.0               # s, > 0
    partitions = 32              # integer in [2, 4096]
    objective = "power"          # power | base_path | com_path | "com_path + 0.1*power"
    guess = "auto"               # auto | linear | base_path | com_path | ballistic
    transcription = "hermite_simpson"   # trapezoidal | hermite_simpson | thesis_fd
    backend = "mujoco"           # mujoco | symbolic
    mode = "default"             # default | thesis: sets [stiffness] and [resolution] defaults
    floor = true                 # no moving site below z = 0 between the pose instants
                                 # (default true for planar chains, false for other models)

    [initial]                    # planar chains (the lamp): thesis units, x0, y0 in m and
    x0 = 0.0                     # q1.. absolute angles in degrees; any other model: its joint
    ...                          # names, hinges in degrees, slides in metres. All coordinates,
                                 # or qpos = [...] in MuJoCo units (radians)
    [initial.velocity]           # optional, any subset: m/s and deg/s, or qvel = [...]
    elbow = 0.0                  # (unnamed velocities are free)
    [final]                      # as [initial], with [final.velocity]
    [[keyframes]]                # any number; t in [0, duration] s and any subset of the
    t = 1.0                      # coordinates; a [keyframes.velocity] table too
    y0 = 2.5
    [stiffness]                  # the lamp's controls, N.m/rad: a number (every spring) or a
    lower = 0.0                  # list (one per spring)
    upper = 1000.0
    guess = 0.0
    [controls]                   # any model's controls (same keys as [stiffness]; a number, a
    lower = -1.0                 # list, or a table by actuator name); default the actuators'
    upper = 1.0                  # ctrlrange (unbounded where not limited), guess 0 clipped
    [resolution]                 # mesh-resolution bounds; false disables one
    omega_h = 0.25               # (default 0.25 and 0.25 rad; angle_step off for models that
    angle_step = 0.25            # are not planar chains) rad per step
    [path]                       # base_path / com_path: Bezier P1, P2 in m; P0, P3 are the poses
    p1 = [1.0, 1.0]              # site_path: point = a site or body name, and either
    p2 = [3.0, 1.5]              # samples = [[t, x, y, z], ...] (m, joined linearly in time)
    timing = "arc_length"        # or p1, p2 = [x, y, z]; timing: arc_length | parameter
    [solver]
    max_iter = 1000
    tol = 1e-6
    hessian = "auto"             # auto (= exact) | exact | limited-memory
    [solver.ipopt]               # passed to IPOPT as given
    mu_init = 1e-9

Every error names the file, the field, what is accepted and the value received; an unknown key
also names the closest valid one.
"""

from __future__ import annotations

import difflib
import math
import sys
from pathlib import Path
from typing import Any, cast

import numpy as np

from .model import Model, load_model
from .options import (
    BACKENDS,
    GUESSES,
    HESSIANS,
    MAX_PARTITIONS,
    TRANSCRIPTIONS,
    Scenario,
    SolveOptions,
)
from .problem import OBJECTIVES, PATH_TIMINGS, Keyframe, Problem, objective_terms
from .thesis.examples import DURATION, FINAL_POSE, MODES, mode_settings, thesis_example
from .units import Coordinates, thesis_coords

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
)
TABLES = {
    "stiffness": ("lower", "upper", "guess"),
    "controls": ("lower", "upper", "guess"),
    "resolution": ("omega_h", "angle_step"),
    "path": ("p1", "p2", "timing", "point", "samples"),
    "solver": ("max_iter", "tol", "hessian", "ipopt"),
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
    ),
}


class ScenarioError(ValueError):
    """A scenario field is wrong; the message is one line naming it."""


class _Reader:
    def __init__(self, source: str):
        self.source = source

    def fail(self, field: str, accepted: str, got: Any) -> None:
        raise ScenarioError(f"{self.source}: {field}: expected {accepted} (got {got!r})")

    def keys(self, table: dict, allowed: tuple[str, ...], where: str) -> None:
        for key in table:
            if key not in allowed:
                close = difflib.get_close_matches(key, allowed, n=1)
                hint = f"; did you mean '{close[0]}'?" if close else ""
                raise ScenarioError(
                    f"{self.source}: unknown key '{where}{key}'{hint} "
                    f"(accepted: {', '.join(allowed)})"
                )

    def number(self, value: Any, field: str, *, positive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(field, "a number", value)
        if not math.isfinite(value):
            self.fail(field, "a finite number", value)
        if positive and value <= 0:
            self.fail(field, "a number > 0", value)
        return float(value)

    def choice(self, value: Any, field: str, accepted: tuple[str, ...]) -> str:
        if value not in accepted:
            self.fail(field, "one of " + ", ".join(accepted), value)
        return value

    def per_spring(self, value: Any, field: str, nu: int) -> tuple[float, ...]:
        if isinstance(value, list):
            if len(value) != nu:
                self.fail(field, f"a number or a list of {nu} numbers", value)
            return tuple(self.number(v, f"{field}[{i}]") for i, v in enumerate(value))
        return (self.number(value, field),) * nu

    def per_actuator(self, value: Any, field: str, names: tuple[str, ...], default) -> tuple:
        """A number, a list (one per actuator) or a table by actuator name (others: default)."""
        if isinstance(value, dict):
            self.keys(value, names, f"{field}.")
            return tuple(
                self.number(value[n], f"{field}.{n}") if n in value else d
                for n, d in zip(names, default, strict=True)
            )
        return self.per_spring(value, field, len(names))


def _pose(
    r: _Reader, table: Any, field: str, cs: Coordinates, *, full: bool, vector: str = "qpos"
) -> tuple[np.ndarray, list]:
    """Rows and SI values of a pose table (coordinates, see units.Coordinates, or qpos); with
    vector="qvel" the same for a velocity table (m/s, deg/s, or qvel in MuJoCo units)."""
    if not isinstance(table, dict):
        r.fail(field, "a table of coordinates", table)
    coords, nq = cs.names, len(cs.names)
    extra = ("t", "velocity") if not full else ("velocity",)
    allowed = coords + (vector,) + (extra if vector == "qpos" else ())
    r.keys(table, allowed, f"{field}.")
    given = {k: v for k, v in table.items() if k not in ("t", "velocity")}
    if vector in given:
        if len(given) > 1:
            raise ScenarioError(f"{r.source}: {field}: give either {vector} or coordinates")
        q = given[vector]
        if not isinstance(q, list) or len(q) != nq:
            r.fail(f"{field}.{vector}", f"a list of {nq} numbers (MuJoCo units)", q)
        values = [r.number(v, f"{field}.{vector}[{i}]") for i, v in enumerate(q)]
        return np.eye(nq), values
    names = tuple(c for c in coords if c in given)
    if full and len(names) != nq:
        missing = [c for c in coords if c not in given]
        raise ScenarioError(
            f"{r.source}: {field}: missing {', '.join(missing)} (a full pose "
            f"needs {', '.join(coords)}, or {vector})"
        )
    if not names:
        raise ScenarioError(f"{r.source}: {field}: constrains no coordinate")
    values = [r.number(given[c], f"{field}.{c}") for c in names]
    return cs.rows(names), list(cs.values_si(names, tuple(values)))


def _velocity(r: _Reader, table: dict, field: str, cs: Coordinates, t: float) -> list[Keyframe]:
    """The optional velocity subtable of a pose or keyframe as a velocity keyframe."""
    if "velocity" not in table:
        return []
    rows, values = _pose(r, table["velocity"], f"{field}.velocity", cs, full=False, vector="qvel")
    label = f"{field}: " + ",".join(table["velocity"])
    return [Keyframe(t, tuple(map(tuple, rows)), tuple(values), label, order=1)]


def resolve_model_path(text: str, base_dir: Path | None) -> Path:
    """A scenario's model: a path relative to the scenario, or "pkg:PACKAGE/path/in/it.xml"
    inside an installed Python package (found without importing it)."""
    if not text.startswith("pkg:"):
        return (base_dir or Path(".")) / text
    import importlib.util

    package, _, inner = text.removeprefix("pkg:").partition("/")
    spec = importlib.util.find_spec(package) if package.isidentifier() else None
    if spec is None or not spec.submodule_search_locations:
        raise ScenarioError(
            f"model '{text}': the Python package '{package}' is not installed (for the "
            "dm_control suite: pip install 'stc_mj[thirdparty]')"
        )
    return Path(list(spec.submodule_search_locations)[0]) / inner


def load_scenario(path: str | Path) -> Scenario:
    """Read and check a scenario file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"scenario file not found: {path}")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    return scenario_problem(data, source=str(path), base_dir=path.parent)


def scenario_problem(
    data: dict, *, source: str = "scenario", base_dir: Path | None = None
) -> Scenario:
    """The Scenario (problem and options) of parsed TOML data; every error names the field."""
    r = _Reader(source)
    r.keys(data, TOP, "")
    for name, allowed in TABLES.items():
        if name in data:
            if not isinstance(data[name], dict):
                r.fail(name, "a table", data[name])
            r.keys(data[name], allowed, f"{name}.")
    model = _scenario_model(r, data, base_dir)
    m = model.mj
    cs = model.coordinates
    nu = m.nu
    lamp = model.is_planar_chain  # the lamp's units, springs and floor

    mode = r.choice(data.get("mode", "default"), "mode", MODES)
    fields: dict[str, Any] = mode_settings(mode)
    springs = model.controls_are_stiffness  # the lamp's: the modes' stiffness bounds apply
    if lamp and springs:
        fields["ctrl_lower"], fields["ctrl_upper"], fields["ctrl_guess"] = (
            (fields[k][0],) * nu for k in ("ctrl_lower", "ctrl_upper", "ctrl_guess")
        )
    else:
        fields.update(_model_controls(m))
    if not lamp:
        fields["max_angle_step"] = None
    if "stiffness" in data and "controls" in data:
        raise ScenarioError(f"{source}: give [stiffness] or [controls], not both")
    table_name = "stiffness" if "stiffness" in data else "controls"
    stiff = data.get(table_name, {})
    names = model.actuator_names
    for key, name in (("lower", "ctrl_lower"), ("upper", "ctrl_upper"), ("guess", "ctrl_guess")):
        if key in stiff:
            fields[name] = r.per_actuator(stiff[key], f"{table_name}.{key}", names, fields[name])
    if "guess" not in stiff and not (lamp and springs):  # 0 where allowed, else nearest bound
        fields["ctrl_guess"] = tuple(
            float(np.clip(0.0, lo, hi))
            for lo, hi in zip(fields["ctrl_lower"], fields["ctrl_upper"], strict=True)
        )
    for key, name in (("omega_h", "max_stiffness_omega_h"), ("angle_step", "max_angle_step")):
        if key in data.get("resolution", {}):
            v = data["resolution"][key]
            fields[name] = None if v is False else r.number(v, f"resolution.{key}", positive=True)

    duration = r.number(data.get("duration", DURATION), "duration", positive=True)
    partitions = data.get("partitions", 32)
    if (
        isinstance(partitions, bool)
        or not isinstance(partitions, int)
        or not (2 <= partitions <= MAX_PARTITIONS)
    ):
        r.fail("partitions", f"an integer in [2, {MAX_PARTITIONS}]", partitions)
    for key in ("initial", "final"):
        if key not in data:
            raise ScenarioError(f"{source}: missing [{key}] pose (x0, y0, q1.. or qpos)")
    poses = []
    keyframes = []
    for key, t in (("initial", 0.0), ("final", duration)):
        rows, values = _pose(r, data[key], key, cs, full=True)
        poses.append(tuple(np.linalg.solve(rows, values)))
        keyframes += _velocity(r, data[key], key, cs, t)
    raw = data.get("keyframes", [])
    if not isinstance(raw, list):
        r.fail("keyframes", "an array of tables [[keyframes]]", raw)
    for i, k in enumerate(raw):
        field = f"keyframes[{i}]"
        if not isinstance(k, dict) or "t" not in k:
            r.fail(field, "a table with t (s) and coordinates", k)
        t = r.number(k["t"], f"{field}.t")
        if not 0 <= t <= duration:
            r.fail(f"{field}.t", f"a time in [0, {duration}] s", t)
        label = ",".join(c for c in k if c not in ("t", "velocity"))
        if label:
            rows, values = _pose(r, k, field, cs, full=False)
            keyframes.append(Keyframe(t, tuple(map(tuple, rows)), tuple(values), label))
        elif "velocity" not in k:
            raise ScenarioError(f"{source}: {field}: constrains no coordinate")
        keyframes += _velocity(r, k, field, cs, t)

    path = data.get("path", {})
    bezier = tuple(
        tuple(r.number(x, f"path.{key}[{j}]") for j, x in enumerate(_pair(r, path[key], key)))
        if key in path
        else default
        for key, default in (("p1", (1.0, 1.0)), ("p2", (3.0, 1.5)))
    )
    point = path.get("point")
    if point is not None and not isinstance(point, str):
        r.fail("path.point", "a site or body name", point)
    samples = path.get("samples", [])
    if not isinstance(samples, list) or any(
        not isinstance(row, list) or len(row) != 4 for row in samples
    ):
        r.fail("path.samples", "a list of [t, x, y, z] rows (s, m)", samples)
    samples = tuple(
        tuple(r.number(x, f"path.samples[{i}]") for x in row) for i, row in enumerate(samples)
    )
    solver = data.get("solver", {})
    max_iter = solver.get("max_iter", 1000)
    if isinstance(max_iter, bool) or not isinstance(max_iter, int) or not 1 <= max_iter <= 100000:
        r.fail("solver.max_iter", "an integer in [1, 100000]", max_iter)
    tol = r.number(solver.get("tol", 1e-6), "solver.tol", positive=True)
    ipopt = solver.get("ipopt", {})
    if not isinstance(ipopt, dict):
        r.fail("solver.ipopt", "a table of IPOPT options", ipopt)
    floor = data.get("floor", lamp)
    if not isinstance(floor, bool):
        r.fail("floor", "true or false", floor)
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str):
        r.fail("name", "a string", name)
    ctrl_guess = fields.pop("ctrl_guess")
    try:
        problem = Problem(
            model=model,
            duration=duration,
            initial_qpos=poses[0],
            final_qpos=poses[1],
            keyframes=tuple(keyframes),
            name=name,
            objective=_objective(r, data.get("objective", "power")),
            mode=mode,
            floor=floor,
            bezier=cast("tuple[tuple[float, ...], tuple[float, ...]]", bezier),  # p1, p2
            path_point=point,
            path_samples=cast("tuple[tuple[float, float, float, float], ...]", samples),
            path_timing=r.choice(path.get("timing", "arc_length"), "path.timing", PATH_TIMINGS),
            **fields,
        )
        options = SolveOptions(
            partitions=partitions,
            transcription=r.choice(
                data.get("transcription", "hermite_simpson"), "transcription", TRANSCRIPTIONS
            ),
            backend=r.choice(data.get("backend", "mujoco"), "backend", BACKENDS),
            hessian=r.choice(solver.get("hessian", "auto"), "solver.hessian", HESSIANS),
            guess=r.choice(data.get("guess", "auto"), "guess", GUESSES),
            ctrl_guess=ctrl_guess,
            max_iter=max_iter,
            tol=tol,
            ipopt=tuple(dict(ipopt).items()),  # SolveOptions sorts them
        )
        return Scenario(problem, options)
    except ScenarioError:
        raise
    except ValueError as exc:
        raise ScenarioError(f"{source}: {exc}") from None


def _scenario_model(r: _Reader, data: dict, base_dir: Path | None) -> Model:
    """The scenario's model: its MJCF file, its [figure], or the packaged lamp."""
    if "model" in data and "figure" in data:
        raise ScenarioError(f"{r.source}: give either model (an MJCF file) or [figure], not both")
    try:
        if "figure" in data:
            model = load_model(_figure_xml(r, data["figure"]))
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


def _figure_xml(r: _Reader, table: dict) -> str:
    """The [figure] table's MJCF (built in memory; the run folder keeps the compiled model)."""
    from .figure import Figure, build_xml

    def numbers(key, positive=True):
        v = table[key]
        if not isinstance(v, list) or not v:
            r.fail(f"figure.{key}", "a non-empty list of numbers, one per link", v)
        return tuple(r.number(x, f"figure.{key}[{i}]", positive=positive) for i, x in enumerate(v))

    for key in ("lengths", "radii"):
        if key not in table:
            raise ScenarioError(f"{r.source}: [figure] needs {key} (m, one per link)")
    if ("densities" in table) == ("masses" in table):
        raise ScenarioError(f"{r.source}: [figure] needs densities (kg/m^3) or masses (kg)")
    lengths, radii = numbers("lengths"), numbers("radii")
    n = len(lengths)
    kw: dict[str, Any] = {}
    if "springs" in table:
        sp = table["springs"]
        if not isinstance(sp, list) or any(not isinstance(x, bool) for x in sp):
            r.fail("figure.springs", f"a list of {n - 1} true/false, one per joint", sp)
        kw["springs"] = tuple(sp)
    if "rest_angles" in table:
        kw["rest_angles"] = tuple(math.radians(x) for x in numbers("rest_angles", False))
    if "stiffness_lower" in table or "stiffness_upper" in table:
        lo = table.get("stiffness_lower", 0.0)
        hi = table.get("stiffness_upper", 1000.0)
        lo = r.number(lo, "figure.stiffness_lower")
        hi = r.number(hi, "figure.stiffness_upper", positive=True)
        kw["stiffness_bounds"] = ((lo, hi),) * (n - 1)
    if "limits" in table:
        lim = table["limits"]
        if not isinstance(lim, list):
            r.fail("figure.limits", f"a list of {n - 1} [low, high] pairs in degrees or false", lim)
        kw["limits"] = tuple(
            None
            if x is False
            else tuple(math.radians(r.number(y, f"figure.limits[{i}]", positive=False)) for y in x)
            for i, x in enumerate(lim)
        )
    try:
        if "masses" in table:
            fig = Figure.from_masses(lengths, radii, numbers("masses"), **kw)
        else:
            fig = Figure(lengths, radii, numbers("densities"), **kw)
        xml = build_xml(fig)
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"{r.source}: [figure]: {exc}") from None
    return xml


def _objective(r: _Reader, value: Any) -> str:
    """A name, a sum string like 'com_path + 0.1*power', or a table {name = weight}."""
    if isinstance(value, dict):
        r.keys(value, OBJECTIVES, "objective.")
        value = " + ".join(
            f"{r.number(w, f'objective.{k}', positive=True):g}*{k}" for k, w in value.items()
        )
    if not isinstance(value, str):
        r.fail("objective", "one of " + ", ".join(OBJECTIVES) + " or a table of weights", value)
    try:
        objective_terms(value)
    except ValueError:
        r.fail("objective", "one of " + ", ".join(OBJECTIVES) + " or a weighted sum", value)
    return value


def _pair(r: _Reader, value: Any, key: str) -> list:
    if not isinstance(value, list) or len(value) not in (2, 3):
        r.fail(f"path.{key}", "[x, z] or (site_path) [x, y, z] in metres", value)
    return value


def _model_controls(m) -> dict:
    """Control bounds from the model's ctrlrange (unbounded where not limited)."""
    lower, upper = [], []
    for a in range(m.nu):
        limited = bool(m.actuator_ctrllimited[a])
        lower.append(float(m.actuator_ctrlrange[a, 0]) if limited else -math.inf)
        upper.append(float(m.actuator_ctrlrange[a, 1]) if limited else math.inf)
    return {"ctrl_lower": tuple(lower), "ctrl_upper": tuple(upper), "ctrl_guess": (0.0,) * m.nu}


def example_scenario(
    name: str,
    *,
    mode: str = "default",
    transcription: str = "hermite_simpson",
    backend: str = "mujoco",
) -> str:
    """A thesis example written out as a scenario file (TOML text)."""
    import tomli_w

    ex = thesis_example(name)
    settings = mode_settings(mode)
    coords = thesis_coords(len(FINAL_POSE))
    data: dict[str, Any] = {
        "name": name,
        "duration": DURATION,
        "partitions": ex.partitions,
        "objective": ex.objective,
        "transcription": transcription,
        "backend": backend,
        "mode": mode,
        "floor": True,
        "initial": dict(zip(coords, map(float, ex.initial_pose), strict=True)),
        "final": dict(zip(coords, map(float, FINAL_POSE), strict=True)),
        "stiffness": {
            "lower": settings["ctrl_lower"][0],
            "upper": settings["ctrl_upper"][0],
            "guess": settings["ctrl_guess"][0],
        },
        "resolution": {
            "omega_h": settings["max_stiffness_omega_h"] or False,
            "angle_step": settings["max_angle_step"] or False,
        },
        "solver": {"max_iter": 1000, "tol": 1e-6},
    }
    if ex.objective != "power":
        data["path"] = {"p1": [1.0, 1.0], "p2": [3.0, 1.5], "timing": "arc_length"}
    head = (
        f"# Thesis example {name}: {ex.objective}, initial angles "
        f"{', '.join(f'{a:g}' for a in ex.initial_angles_deg)} deg, {ex.partitions} "
        f"partitions.\n# Units: x0, y0 in metres; q1..q3 absolute angles in degrees; "
        "stiffness in N.m/rad.\n"
    )
    return head + tomli_w.dumps(data)


__all__ = ["ScenarioError", "example_scenario", "load_scenario", "scenario_problem"]
