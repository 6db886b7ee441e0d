"""The spacetime-constraints problem as a frozen record, checked on creation.

All quantities in MuJoCo units and order: qpos in metres and radians (relative hinge angles),
ctrl in the actuators' units (the lamp's springs: stiffness in N.m/rad), time in seconds.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

MAX_PARTITIONS = 4096
OBJECTIVES = ("power", "base_path", "com_path", "effort", "force", "site_path")
GUESSES = ("auto", "linear", "base_path", "com_path", "ballistic")
HESSIANS = ("auto", "exact", "limited-memory")
PATH_TIMINGS = ("arc_length", "parameter")
BACKENDS = ("mujoco", "symbolic")


@dataclass(frozen=True)
class Keyframe:
    """A linear constraint at time t: rows @ qpos(t) = values (order 0, a pose; m and rad) or
    rows @ qvel(t) = values (order 1, a velocity; m/s and rad/s), one row per coordinate.

    label names the constrained coordinates, e.g. "q2=60deg" for a person reading errors.
    """

    t: float
    rows: tuple[tuple[float, ...], ...]
    values: tuple[float, ...]
    label: str = ""
    order: int = 0

    def __post_init__(self) -> None:
        _finite("keyframe.t", self.t)
        if self.order not in (0, 1):
            raise ValueError(f"keyframe order must be 0 (pose) or 1 (velocity), got {self.order!r}")
        if len(self.rows) != len(self.values) or not self.rows:
            raise ValueError(
                f"keyframe at t={self.t}: need one value per row (got "
                f"{len(self.rows)} rows, {len(self.values)} values)"
            )
        for v in self.values:
            _finite(f"keyframe at t={self.t} value", v)


@dataclass(frozen=True)
class Problem:
    """Find q(t), ctrl(t) on [0, duration] from initial_qpos to final_qpos obeying the dynamics.

    Velocities at both ends are free (take-off and landing speeds are part of the answer) unless
    a velocity keyframe (order 1) fixes some of them.
    ctrl_lower/upper bound every control at every point; ctrl_guess starts the solver.
    floor: no site of the model below z = 0 at any point but the two pose instants.
    hessian: "exact" (symbolic: automatic differentiation; mujoco: central differences of
    MuJoCo's Jacobians), "limited-memory" (IPOPT's L-BFGS) or "auto" (see collocation.py).
    max_stiffness_omega_h / max_angle_step are the mesh-resolution bounds (None: off): the
    springs' natural frequency times the step, and the change of any absolute angle per step.
    """

    duration: float
    partitions: int
    initial_qpos: tuple[float, ...]
    final_qpos: tuple[float, ...]
    ctrl_lower: tuple[float, ...]
    ctrl_upper: tuple[float, ...]
    ctrl_guess: tuple[float, ...]
    keyframes: tuple[Keyframe, ...] = ()
    name: str = "custom"
    objective: str = "power"
    transcription: str = "hermite_simpson"
    backend: str = "mujoco"
    mode: str = "default"
    floor: bool = True
    model_path: str | None = None
    max_stiffness_omega_h: float | None = None
    max_angle_step: float | None = None
    max_iter: int = 1000
    tol: float = 1e-6
    ipopt_options: dict = field(default_factory=dict)
    bezier: tuple[tuple[float, ...], tuple[float, ...]] = ((1.0, 1.0), (3.0, 1.5))
    path_point: str | None = None  # site_path: the site (or body centre of mass) that follows
    path_samples: tuple[tuple[float, float, float, float], ...] = ()  # (t s, x, y, z m)
    path_timing: str = "arc_length"
    guess: str = "auto"
    hessian: str = "auto"
    bound_ctrl_interpolant: bool = True  # the controls between points stay within the bounds

    def __post_init__(self) -> None:
        _finite("duration", self.duration)
        if self.duration <= 0:
            raise ValueError(f"duration must be > 0 s (got {self.duration})")
        if not isinstance(self.partitions, int) or not 2 <= self.partitions <= MAX_PARTITIONS:
            raise ValueError(
                f"partitions must be an integer in [2, {MAX_PARTITIONS}] (got {self.partitions!r})"
            )
        nq = len(self.initial_qpos)
        if len(self.final_qpos) != nq:
            raise ValueError(f"final_qpos has {len(self.final_qpos)} entries, initial_qpos {nq}")
        for name in ("initial_qpos", "final_qpos", "ctrl_lower", "ctrl_upper", "ctrl_guess"):
            for i, x in enumerate(getattr(self, name)):
                _finite(f"{name}[{i}]", x, allow_inf=name in ("ctrl_lower", "ctrl_upper"))
        nu = len(self.ctrl_lower)
        if len(self.ctrl_upper) != nu or len(self.ctrl_guess) != nu:
            raise ValueError("ctrl_lower, ctrl_upper and ctrl_guess need one entry per actuator")
        bounds = zip(self.ctrl_lower, self.ctrl_upper, self.ctrl_guess, strict=True)
        for i, (lo, hi, g) in enumerate(bounds):
            if not lo < hi:
                raise ValueError(f"ctrl bound {i}: lower {lo} must be < upper {hi}")
            if not lo <= g <= hi:
                raise ValueError(f"ctrl_guess[{i}] = {g} is outside [{lo}, {hi}]")
        for k in self.keyframes:
            if not 0 <= k.t <= self.duration:
                raise ValueError(
                    f"keyframe '{k.label}' at t = {k.t} s is outside [0, {self.duration}] s"
                )
            if any(len(r) != nq for r in k.rows):
                raise ValueError(f"keyframe '{k.label}': rows need {nq} entries")
        objective_terms(self.objective)
        _choice("guess", self.guess, GUESSES)
        _choice("hessian", self.hessian, HESSIANS)
        _choice("backend", self.backend, BACKENDS)
        _choice("path_timing", self.path_timing, PATH_TIMINGS)
        if len(self.bezier) != 2 or any(len(b) not in (2, 3) for b in self.bezier):
            raise ValueError(
                "bezier needs the two interior control points P1, P2 as (x, z) m, or (x, y, z) m "
                "for site_path"
            )
        for i, b in enumerate(self.bezier):
            for x in b:
                _finite(f"bezier P{i + 1}", x)
        if any(name == "site_path" for _, name in objective_terms(self.objective)):
            if not self.path_point:
                raise ValueError("objective site_path needs path_point (a site or body name)")
            if not self.path_samples and any(len(b) != 3 for b in self.bezier):
                raise ValueError("site_path: give path_samples, or bezier P1, P2 as (x, y, z) m")
        times = [row[0] for row in self.path_samples]
        for i, row in enumerate(self.path_samples):
            if len(row) != 4:
                raise ValueError(f"path_samples[{i}] must be (t, x, y, z) (got {row!r})")
            for x in row:
                _finite(f"path_samples[{i}]", x)
        if times and (times != sorted(times) or len(set(times)) != len(times)):
            raise ValueError("path_samples times must be strictly increasing")
        if times and (times[0] > 0 or times[-1] < self.duration):
            raise ValueError(
                f"path_samples must cover [0, {self.duration}] s (got {times[0]}..{times[-1]})"
            )
        for name in ("max_stiffness_omega_h", "max_angle_step"):
            x = getattr(self, name)
            if x is not None and (not math.isfinite(x) or x <= 0):
                raise ValueError(f"{name} must be > 0 or None (got {x})")
        if not isinstance(self.max_iter, int) or not 1 <= self.max_iter <= 100000:
            raise ValueError(f"max_iter must be an integer in [1, 100000] (got {self.max_iter!r})")
        if not (math.isfinite(self.tol) and 1e-14 <= self.tol <= 1.0):
            raise ValueError(f"tol must be in [1e-14, 1] (got {self.tol})")

    @property
    def h(self) -> float:
        return self.duration / self.partitions

    def to_dict(self) -> dict:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict) -> Problem:
        d = dict(d)
        d["keyframes"] = tuple(
            Keyframe(
                k["t"],
                tuple(tuple(r) for r in k["rows"]),
                tuple(k["values"]),
                k["label"],
                k.get("order", 0),
            )
            for k in d.get("keyframes", ())
        )
        for name in ("initial_qpos", "final_qpos", "ctrl_lower", "ctrl_upper", "ctrl_guess"):
            d[name] = tuple(d[name])
        if "bezier" in d:
            d["bezier"] = tuple(tuple(b) for b in d["bezier"])
        d["path_samples"] = tuple(tuple(r) for r in d.get("path_samples", ()))
        return Problem(**d)


def objective_terms(text: str) -> tuple[tuple[float, str], ...]:
    """'power' or a weighted sum like 'com_path + 0.1*power' -> ((weight, name), ...)."""
    terms = []
    for part in str(text).split("+"):
        weight, _, name = part.strip().rpartition("*")
        name = name.strip()
        if name not in OBJECTIVES:
            raise ValueError(
                f"unknown objective '{name}' in '{text}'; accepted: "
                f"{', '.join(OBJECTIVES)}, or a sum like 'com_path + 0.1*power'"
            )
        try:
            w = float(weight) if weight.strip() else 1.0
        except ValueError:
            raise ValueError(
                f"objective weight '{weight.strip()}' in '{text}' is not a number"
            ) from None
        if not math.isfinite(w) or w <= 0:
            raise ValueError(f"objective weight {w} in '{text}' must be > 0 and finite")
        terms.append((w, name))
    return tuple(terms)


def _finite(name: str, x: float, allow_inf: bool = False) -> None:
    if not isinstance(x, (int, float)) or math.isnan(x) or (math.isinf(x) and not allow_inf):
        raise ValueError(f"{name} must be a finite number (got {x!r})")


def _choice(name: str, value: str, accepted: tuple[str, ...]) -> None:
    if value not in accepted:
        raise ValueError(f"unknown {name} '{value}'; accepted: {', '.join(accepted)}")
