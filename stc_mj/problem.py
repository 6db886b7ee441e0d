"""The spacetime-constraints problem, the physics statement, as a frozen hashable record.

All quantities in MuJoCo units and order: qpos in metres and radians (relative hinge angles),
ctrl in the actuators' units (the lamp's springs: stiffness in N.m/rad), time in seconds. How to
solve it (mesh, transcription, backend, solver settings) is `options.SolveOptions`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any, cast

import numpy as np

from .model import Model, load_model
from .objectives import OBJECTIVES as OBJECTIVES  # re-exported: the registry lives there
from .objectives import objective_terms
from .phases import Contact, Phase, check_schedule

PATH_TIMINGS = ("arc_length", "parameter")
ON_FLOOR_TOL = 1e-6  # m: a stance site of a fixed pose this close to the floor is on it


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


@dataclass(frozen=True, kw_only=True)
class Problem:
    """Find q(t), ctrl(t) on [0, duration] from initial_qpos to final_qpos obeying the dynamics.

    model: the mechanism (a `Model`; a path, MJCF string or MjModel is resolved on creation;
    None: the packaged lamp). Velocities at both ends are free (take-off and landing speeds are
    part of the answer) unless a velocity keyframe (order 1) fixes some of them.
    ctrl_lower/upper bound every control at every point (the actuators' units).
    floor: no moving site of the model below z = 0 m at any point but the two pose instants.
    max_stiffness_omega_h / max_angle_step are the mesh-resolution bounds (None: off): each
    spring's natural frequency times a step (rad), and the change of any absolute angle per
    step (rad). resolution_step: that step, s: the bounds are then physical (a natural
    frequency of at most max_stiffness_omega_h / resolution_step rad/s, an angular speed of
    at most max_angle_step / resolution_step rad/s) and the same on every mesh; None: the
    solve's own mesh step (the bounds then grow with the mesh, and so does the schedule that
    sits on them: measured on MTB1c, 100% of its range between 64 and 128 partitions).
    mode: "default" or "thesis", the formulation the bounds came from (a label).
    bound_ctrl_interpolant: the controls between points stay within the bounds too.
    contact, phases: the sites that may touch the floor and the schedule of stance and flight
    phases (see `phases.py`); none: a contact-free motion (the thesis's flights).
    Hashable: equal problems (same model, same numbers) hash alike.
    """

    model: Model = None  # type: ignore[assignment]  # None -> the packaged lamp
    duration: float
    initial_qpos: tuple[float, ...]
    final_qpos: tuple[float, ...]
    ctrl_lower: tuple[float, ...]
    ctrl_upper: tuple[float, ...]
    keyframes: tuple[Keyframe, ...] = ()
    name: str = "custom"
    objective: str = "power"
    mode: str = "default"
    floor: bool = True
    max_stiffness_omega_h: float | None = None
    max_angle_step: float | None = None
    resolution_step: float | None = None
    bezier: tuple[tuple[float, ...], tuple[float, ...]] = ((1.0, 1.0), (3.0, 1.5))
    path_point: str | None = None  # site_path: the site (or body centre of mass) that follows
    path_samples: tuple[tuple[float, float, float, float], ...] = ()  # (t s, x, y, z m)
    path_timing: str = "arc_length"
    bound_ctrl_interpolant: bool = True
    contact: Contact | None = None
    phases: tuple[Phase, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "model", load_model(self.model))
        if self.model.mj.nq == 0:
            raise ValueError(
                f"model '{self.model.source}' has no degrees of freedom (no joints): "
                "nothing to move"
            )
        for name in ("initial_qpos", "final_qpos", "ctrl_lower", "ctrl_upper"):
            object.__setattr__(self, name, tuple(float(x) for x in getattr(self, name)))
        _finite("duration", self.duration)
        if self.duration <= 0:
            raise ValueError(f"duration must be > 0 s (got {self.duration})")
        nq = len(self.initial_qpos)
        if len(self.final_qpos) != nq:
            raise ValueError(f"final_qpos has {len(self.final_qpos)} entries, initial_qpos {nq}")
        for name in ("initial_qpos", "final_qpos", "ctrl_lower", "ctrl_upper"):
            for i, x in enumerate(getattr(self, name)):
                _finite(f"{name}[{i}]", x, allow_inf=name in ("ctrl_lower", "ctrl_upper"))
        if len(self.ctrl_upper) != len(self.ctrl_lower):
            raise ValueError("ctrl_lower and ctrl_upper need one entry per actuator")
        for i, (lo, hi) in enumerate(zip(self.ctrl_lower, self.ctrl_upper, strict=True)):
            if not lo < hi:
                raise ValueError(f"ctrl bound {i}: lower {lo} must be < upper {hi}")
        for k in self.keyframes:
            if not 0 <= k.t <= self.duration:
                raise ValueError(
                    f"keyframe '{k.label}' at t = {k.t} s is outside [0, {self.duration}] s"
                )
            if any(len(r) != nq for r in k.rows):
                raise ValueError(f"keyframe '{k.label}': rows need {nq} entries")
        objective_terms(self.objective)
        object.__setattr__(self, "phases", tuple(self.phases))
        check_schedule(self.contact, self.phases, self.duration)
        self._check_contact_sites()
        _choice("path_timing", self.path_timing, PATH_TIMINGS)
        self._check_path()
        for name in ("max_stiffness_omega_h", "max_angle_step", "resolution_step"):
            x = getattr(self, name)
            if x is not None and (not math.isfinite(x) or x <= 0):
                raise ValueError(f"{name} must be > 0 or None (got {x})")

    def resolution_h(self, partitions: int) -> float:
        """The step (s) the resolution bounds are stated for: resolution_step, else the mesh
        step of a solve with `partitions` intervals."""
        return self.resolution_step or self.duration / partitions

    def _check_path_point_moves(self) -> None:
        """site_path's point must be on a body some joint moves (the world's never follows)."""
        kin, name = self.model.kinematics, str(self.path_point)
        kin.point(name)  # refuses an unknown name, listing the sites and bodies
        if name in kin.site_names:
            moves = kin.site_names.index(name) in kin.moving_sites
        else:
            from .dynamics.kinematics import moving_bodies

            moves = kin.body_names.index(name) in moving_bodies(self.model.mj)
        if not moves:
            raise ValueError(
                f"path_point '{name}' is on a body no joint moves (the world or a fixed body): "
                "it cannot follow a path"
            )

    def _check_contact_sites(self) -> None:
        if self.contact is None:
            return
        kin = self.model.kinematics
        for s in self.contact.sites:
            if s not in kin.site_names:
                raise ValueError(
                    f"contact site '{s}' is not a site of the model; sites: "
                    f"{', '.join(kin.site_names) or 'none'}"
                )
            if kin.site_names.index(s) not in kin.moving_sites:
                raise ValueError(f"contact site '{s}' is on a body no joint moves")
        ends = ((0, self.initial_qpos, "initial"), (-1, self.final_qpos, "final"))
        for i, qpos, which in ends:
            ph = self.phases[i]
            if ph.kind != "stance":
                continue
            z = np.array(kin.site_positions(np.array(qpos)))[2]
            for s in ph.sites:
                height = float(z[kin.site_names.index(s)])
                if abs(height - self.contact.floor) > ON_FLOOR_TOL:
                    n = len(self.phases) if i == -1 else 1
                    raise ValueError(
                        f"phase {n} (stance): the {which} pose puts site '{s}' at z = "
                        f"{height:.6g} m, not on the floor (z = {self.contact.floor:g} m, "
                        f"within {ON_FLOOR_TOL:g} m)"
                    )

    def _check_path(self) -> None:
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
            self._check_path_point_moves()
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

    def __repr__(self) -> str:
        return (
            f"Problem({self.name!r}, objective={self.objective!r}, duration={self.duration:g} s, "
            f"model={self.model.source!r}, mode={self.mode!r})"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields; the model as its source and SHA-256 (the run folder holds it)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            x = getattr(self, f.name)
            if f.name == "model":
                out["model"] = {"source": x.source, "sha256": x.digest}
            elif f.name == "keyframes":
                out["keyframes"] = [
                    {
                        "t": k.t,
                        "rows": k.rows,
                        "values": k.values,
                        "label": k.label,
                        "order": k.order,
                    }
                    for k in x
                ]
            elif f.name == "contact":
                out["contact"] = None if x is None else asdict(x)
            elif f.name == "phases":
                out["phases"] = [asdict(ph) for ph in x]
            else:
                out[f.name] = x
        return out

    @staticmethod
    def from_dict(d: dict[str, Any], model: Model | None) -> Problem:
        """Inverse of to_dict, with the model read from the run folder."""
        d = {k: v for k, v in d.items() if k in _PROBLEM_FIELDS and k != "model"}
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
        if "bezier" in d:
            d["bezier"] = tuple(tuple(b) for b in d["bezier"])
        d["path_samples"] = tuple(tuple(r) for r in d.get("path_samples", ()))
        if d.get("contact") is not None:
            c = d["contact"]
            d["contact"] = Contact(
                tuple(c["sites"]),
                c["friction"],
                c["floor"],
                c.get("clearance", 0.0),
                c.get("landing", "at_rest"),
                c.get("impact_cost", 0.0),
            )
        d["phases"] = tuple(
            Phase(
                ph["kind"],
                ph["duration"],
                tuple(ph["sites"]),
                bool(ph.get("free", False)),
                ph.get("min_duration"),
                ph.get("max_duration"),
            )
            for ph in d.get("phases", ())
        )
        # None -> the packaged lamp, as the model field's default
        return Problem(model=cast(Model, model), **d)


def _finite(name: str, x: float, allow_inf: bool = False) -> None:
    if not isinstance(x, (int, float)) or math.isnan(x) or (math.isinf(x) and not allow_inf):
        raise ValueError(f"{name} must be a finite number (got {x!r})")


def _choice(name: str, value: str, accepted: tuple[str, ...]) -> None:
    if value not in accepted:
        raise ValueError(f"unknown {name} '{value}'; accepted: {', '.join(accepted)}")


_PROBLEM_FIELDS = frozenset(f.name for f in fields(Problem))
