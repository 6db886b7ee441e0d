"""Describe a figure by its parts: planar chains of solid cylinders, written as MJCF by MjSpec.

A figure of n >= 1 links: link i has length L_i (m), radius R_i (m) and density (kg/m^3) or mass
(kg); link 1 sits on a free planar base (slides base_x, base_z and hinge q1, its absolute angle);
link i + 1 hangs from the tip of link i by hinge joint{i+1}, optionally with a variable-stiffness
spring spring{i} (ctrl = stiffness in N.m/rad, torque = ctrl (rest - angle), bounds as the
actuator's ctrlrange) or a torque motor motor{i} (ctrl in -1..1 times motor_torque N.m), and
optional joint limits (rad, relative to the parent link). Sites: base, tip1..tipn. The same
conventions as models/luxo.xml, which is this builder's output for the thesis's Table 5.1
parameters up to comments and visuals (a test compares the compiled models).

With feet, link 1 is a foot that can stand on the floor: MuJoCo's contacts are on, and two
spheres of foot_radius (m) under its ends touch the floor, their lowest points the sites heel
(under base) and toe (under tip1), foot_radius below the cylinder's surface side (local -z, the
floor's side when q1 = 0); nothing else touches. A plan pivots about a site, a sphere of radius
r rolls (README, Contact): keep foot_radius small (default 1 mm).
"""

from __future__ import annotations

import math
import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco

TIMESTEP = 2.0**-10  # s: divides every mesh step 2 s / 2^k exactly
THESIS_LAMP: dict[str, Any] = dict(
    lengths=(0.4, 0.4, 0.15), radii=(0.02, 0.005, 0.01), densities=(2700.0,) * 3
)


@dataclass(frozen=True)
class Figure:
    """Per link: lengths, radii (m), densities (kg/m^3); per joint after the first link:
    springs (bool), rest angles (rad), stiffness bounds (N.m/rad), limits (rad or None)."""

    lengths: tuple[float, ...]
    radii: tuple[float, ...]
    densities: tuple[float, ...]
    springs: tuple[bool, ...] | None = None  # default: a spring on every joint
    rest_angles: tuple[float, ...] | None = None  # default 0
    stiffness_bounds: tuple[tuple[float, float], ...] | None = None  # default (0, 1000)
    limits: tuple[tuple[float, float] | None, ...] | None = None  # default none
    name: str = "figure"
    feet: bool = False  # link 1 stands on the floor: contacts on, heel and toe sites
    foot_radius: float = 0.001  # m, the contact spheres under the foot's ends
    actuators: str = "springs"  # "springs" (ctrl = stiffness) or "motors" (ctrl x motor_torque)
    motor_torque: float = 1.0  # N.m at ctrl 1, with actuators = "motors"

    def __post_init__(self) -> None:
        n = len(self.lengths)
        if n < 1:
            raise ValueError("a figure needs at least one link (lengths is empty)")
        for field, values in (("radii", self.radii), ("densities", self.densities)):
            if len(values) != n:
                raise ValueError(
                    f"{field} has {len(values)} entries; lengths has {n} (one per link)"
                )
        for field in ("lengths", "radii", "densities"):
            for i, x in enumerate(getattr(self, field)):
                if not (isinstance(x, (int, float)) and math.isfinite(x) and x > 0):
                    raise ValueError(f"{field}[{i}] must be a finite number > 0 (got {x!r})")
        for field in ("springs", "rest_angles", "stiffness_bounds", "limits"):
            values = getattr(self, field)
            if values is not None and len(values) != n - 1:
                raise ValueError(
                    f"{field} has {len(values)} entries; a {n}-link figure has "
                    f"{n - 1} joints after the first link"
                )
        for i, (lo, hi) in enumerate(self.stiffness_bounds or ()):
            if not lo < hi:
                raise ValueError(f"stiffness_bounds[{i}]: lower {lo} must be < upper {hi}")
        for i, lim in enumerate(self.limits or ()):
            if lim is not None and not lim[0] < lim[1]:
                raise ValueError(f"limits[{i}]: lower {lim[0]} must be < upper {lim[1]} rad")
        if self.actuators not in ("springs", "motors"):
            raise ValueError(f"actuators must be 'springs' or 'motors' (got {self.actuators!r})")
        for field in ("foot_radius", "motor_torque"):
            x = getattr(self, field)
            if not (isinstance(x, (int, float)) and math.isfinite(x) and x > 0):
                raise ValueError(f"{field} must be a finite number > 0 (got {x!r})")

    @staticmethod
    def from_masses(lengths, radii, masses, **kw) -> Figure:
        """Densities from masses (kg) of solid cylinders."""
        dens = tuple(
            m / (math.pi * r * r * L) for m, r, L in zip(masses, radii, lengths, strict=True)
        )
        return Figure(tuple(lengths), tuple(radii), dens, **kw)


def thesis_lamp() -> Figure:
    """The thesis's lamp (Table 5.1): three aluminium links, a spring on each joint."""
    return Figure(name="luxo", **THESIS_LAMP)


def build_spec(fig: Figure) -> mujoco.MjSpec:
    """The figure as an uncompiled MjSpec (see the module docstring for names and conventions)."""
    n = len(fig.lengths)
    spec = mujoco.MjSpec()
    spec.modelname = fig.name
    spec.compiler.degree = False  # joint ranges in radians (MjSpec's default is degrees)
    spec.option.gravity = [0.0, 0.0, -9.81]
    spec.option.timestep = TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4
    flags = int(mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL)
    if not fig.feet:
        flags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    spec.option.disableflags = flags
    spec.worldbody.add_light(name="sun", pos=[2, -3, 4], dir=[-0.3, 0.6, -0.8])
    spec.worldbody.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[10, 2, 0.1],
        pos=[2, 0, 0],
        rgba=[0.8, 0.8, 0.8, 1],
        contype=1 if fig.feet else 0,
        conaffinity=1 if fig.feet else 0,
    )
    hinge, slide = mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE
    colours = [[0.8, 0.3, 0.2, 1], [0.3, 0.3, 0.8, 1], [0.9, 0.8, 0.2, 1], [0.3, 0.7, 0.3, 1]]
    parent = spec.worldbody
    for i in range(n):
        body = parent.add_body(
            name=f"link{i + 1}", pos=[fig.lengths[i - 1], 0, 0] if i else [0, 0, 0]
        )
        if i == 0:
            body.add_joint(name="base_x", type=slide, axis=[1, 0, 0])
            body.add_joint(name="base_z", type=slide, axis=[0, 0, 1])
            body.add_joint(name="q1", type=hinge, axis=[0, -1, 0])
            body.add_site(name="base", pos=[0, 0, 0])
        else:
            joint = body.add_joint(name=f"joint{i + 1}", type=hinge, axis=[0, -1, 0])
            lim = (fig.limits or [None] * n)[i - 1]
            if lim is not None:
                joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
                joint.range = list(lim)
        body.add_geom(
            name=f"link{i + 1}",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            fromto=[0, 0, 0, fig.lengths[i], 0, 0],
            size=[fig.radii[i], 0, 0],
            density=fig.densities[i],
            rgba=colours[i % len(colours)],
            contype=0,
            conaffinity=0,
        )
        body.add_site(name=f"tip{i + 1}", pos=[fig.lengths[i], 0, 0])
        if i == 0 and fig.feet:
            low, r = -fig.radii[0], fig.foot_radius
            for name, x in (("heel", 0.0), ("toe", fig.lengths[0])):
                body.add_site(name=name, pos=[x, 0, low - r])
                body.add_geom(
                    name=name,
                    type=mujoco.mjtGeom.mjGEOM_SPHERE,
                    pos=[x, 0, low],
                    size=[r, 0, 0],
                    density=0.0,
                    rgba=[0.2, 0.2, 0.2, 1],
                )
        parent = body
    for j in range(n - 1):
        if fig.springs is not None and not fig.springs[j]:
            continue
        if fig.actuators == "motors":
            motor = spec.add_actuator(
                name=f"motor{j + 1}", target=f"joint{j + 2}", trntype=mujoco.mjtTrn.mjTRN_JOINT
            )
            motor.gear[0] = fig.motor_torque
            motor.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            motor.ctrlrange = [-1.0, 1.0]
            continue
        rest = (fig.rest_angles or [0.0] * n)[j]
        lo, hi = (fig.stiffness_bounds or [(0.0, 1000.0)] * n)[j]
        act = spec.add_actuator(
            name=f"spring{j + 1}",
            target=f"joint{j + 2}",
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gaintype=mujoco.mjtGain.mjGAIN_AFFINE,
            biastype=mujoco.mjtBias.mjBIAS_NONE,
        )
        act.gainprm[:3] = [rest, -1.0, 0.0]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [lo, hi]
    spec.worldbody.add_camera(name="side", pos=[2, -6, 1.5], xyaxes=[1, 0, 0, 0, 0.24, 0.97])
    return spec


def build_xml(fig: Figure) -> str:
    """MJCF text of the figure (the timestep written exactly: MjSpec rounds to 6 digits)."""
    spec = build_spec(fig)
    spec.compile()  # refuses an inconsistent figure before anything is written
    xml = spec.to_xml()
    return re.sub(r'timestep="[^"]*"', f'timestep="{TIMESTEP!r}"', xml, count=1)


def write_model(fig: Figure, path: str | Path) -> Path:
    """Write the figure's MJCF atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    with os.fdopen(fd, "w") as f:
        f.write(build_xml(fig))
    os.replace(tmp, path)
    return path
