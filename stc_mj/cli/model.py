"""The model commands: `model` (write a figure's MJCF), `inspect` (what stc_mj reads from an
MJCF model) and `examples` (list the thesis's examples or export one as a scenario)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..outcome import EXIT_INPUT
from ..thesis.examples import MODES, examples


def add_model_parsers(sub: argparse._SubParsersAction) -> None:
    """Add `model`, `inspect` and `examples` to the subparsers."""
    f = sub.add_parser("model", help="write the MJCF of a chain of cylinders (a figure)")
    f.add_argument("--links", type=int, required=True, help="number of links, >= 1")
    f.add_argument("--length", required=True, help="m, comma-separated, one per link")
    f.add_argument("--radius", required=True, help="m, one per link (or one for all)")
    f.add_argument("--density", help="kg/m^3, one per link (or one for all)")
    f.add_argument("--mass", help="kg, one per link (instead of --density)")
    f.add_argument("--no-spring", default="", help="comma-separated joint numbers without spring")
    f.add_argument("--out", required=True, help="MJCF file to write")

    i = sub.add_parser(
        "inspect", help="what stc_mj reads from an MJCF model: joints, actuators, sites, notes"
    )
    i.add_argument("model", help="MJCF file, or pkg:PACKAGE/path/in/it.xml")

    e = sub.add_parser("examples", help="list the thesis's examples, or export one as a scenario")
    e.add_argument("--export", metavar="NAME", help="print example NAME as a scenario file")
    e.add_argument("--mode", choices=list(MODES), default="default")


def _print_joints(m) -> None:
    """One line per joint: kind, range and passive forces; one per actuator: gear and range."""
    import mujoco
    import numpy as np

    for j in range(m.njnt):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"#{j}"
        kind = mujoco.mjtJoint(int(m.jnt_type[j])).name.removeprefix("mjJNT_").lower()
        dof = int(m.jnt_dofadr[j])
        rng = ""
        if m.jnt_limited[j]:  # in the units poses are given in: degrees for hinges, metres
            lo, hi = m.jnt_range[j]
            hinge = kind == "hinge"
            lo, hi = (np.degrees(lo), np.degrees(hi)) if hinge else (lo, hi)
            rng = f", range {lo:.4g}..{hi:.4g} {'deg' if hinge else 'm'}"
        passive = [
            f"{label} {x:g}"
            for label, x in (
                ("damping", m.dof_damping[dof]),
                ("stiffness", m.jnt_stiffness[j]),
                ("armature", m.dof_armature[dof]),
            )
            if x
        ]
        adr = int(m.jnt_qposadr[j])
        if kind in ("hinge", "slide"):
            unit, scale = ("deg", 180 / np.pi) if kind == "hinge" else ("m", 1.0)
            if m.qpos0[adr]:  # the joint's ref: qpos0, the pose coordinates' zero
                passive.append(f"ref (qpos0) {m.qpos0[adr] * scale:.4g} {unit}")
            if m.jnt_stiffness[j] and m.qpos_spring[adr] != m.qpos0[adr]:
                passive.append(f"springref {m.qpos_spring[adr] * scale:.4g} {unit}")
        print(f"  joint {name}: {kind}{rng}" + (f"; {', '.join(passive)}" if passive else ""))
    for a in range(m.nu):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or f"#{a}"
        lo, hi = m.actuator_ctrlrange[a] if m.actuator_ctrllimited[a] else (-np.inf, np.inf)
        force = ""
        if m.actuator_forcelimited[a]:
            force = f", force in [{m.actuator_forcerange[a][0]:g}, {m.actuator_forcerange[a][1]:g}]"
        gear = m.actuator_gear[a]
        trn = mujoco.mjtTrn(int(m.actuator_trntype[a])).name.removeprefix("mjTRN_").lower()
        g = f"{gear[0]:g}" if not gear[1:].any() else "(" + " ".join(f"{x:g}" for x in gear) + ")"
        print(f"  actuator {name}: {trn}, gear {g}, ctrl in [{lo:g}, {hi:g}]{force}")
    for t in range(m.ntendon):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_TENDON, t) or f"#{t}"
        rng = f", length range {m.tendon_range[t][0]:g}..{m.tendon_range[t][1]:g} m"
        print(f"  tendon {name}" + (rng if m.tendon_limited[t] else ""))
    fluid = [
        f"{k} {x:g} {u}"
        for k, x, u in (
            ("density", m.opt.density, "kg/m^3"),
            ("viscosity", m.opt.viscosity, "Pa.s"),
        )
        if x
    ]
    if fluid:  # MuJoCo's fluid forces are passive forces: part of the inverse dynamics
        shaped = int(np.count_nonzero(m.geom_fluid[:, 0])) if m.geom_fluid.size else 0
        print(f"  fluid: {', '.join(fluid)}; ellipsoid model on {shaped} geoms (in the residual)")


def inspect_command(args) -> int:
    """Print the model as stc_mj sees it, and whether it can be used (exit 2 if not)."""
    import mujoco

    from ..model import load_model
    from ..nlp.checks import check_model
    from ..scenario import resolve_model_path

    path = resolve_model_path(args.model, Path("."))
    model = load_model(path)
    raw, m = model.written, model.mj
    integrator = mujoco.mjtIntegrator(raw.opt.integrator).name.removeprefix("mjINT_")
    print(f"{path}: nq={m.nq}, nv={m.nv}, nu={m.nu}, timestep {raw.opt.timestep:g} s, {integrator}")
    _print_joints(m)
    kin = None
    try:
        check_model(model, "mujoco")
        kin = model.kinematics
    except ValueError as exc:
        print(f"  cannot be used: {exc}")
    if kin is not None:
        print(f"  sites: {', '.join(kin.site_names) or 'none'}")
        print(f"  pose coordinates: {', '.join(model.coordinates.names)} (m, deg)")
        if kin.unmodelled_actuators:
            print(f"  objectives power/force unavailable: {kin.unmodelled_actuators}")
    for note in model.notes:
        print(f"  note: {note}")
    return 0 if kin is not None else EXIT_INPUT


def _floats(text: str, name: str, n: int) -> tuple[float, ...]:
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise ValueError(f"--{name} must be comma-separated numbers (got '{text}')") from None
    if len(values) == 1:
        values = values * n
    if len(values) != n:
        raise ValueError(
            f"--{name} has {len(values)} values; --links is {n} (one per link, or one for all)"
        )
    return values


def _springs(text: str, n: int) -> tuple[bool, ...] | None:
    """Which joints 2..n have a spring, from --no-spring's joint numbers (None for one link)."""
    try:
        off = {int(x) for x in text.split(",") if x.strip()}
    except ValueError:
        raise ValueError(f"--no-spring must list joint numbers 2..{n} (got '{text}')") from None
    if any(not 2 <= j <= n for j in off):
        raise ValueError(f"--no-spring joints must be in 2..{n} (got {sorted(off)})")
    return tuple(j not in off for j in range(2, n + 1)) if n > 1 else None


def model_command(args) -> int:
    """`stc-mj model`: write the MJCF of a chain of cylinders; returns the exit code."""
    from ..figure import Figure, write_model

    n = args.links
    if not 1 <= n <= 64:
        raise ValueError(f"--links must be an integer in [1, 64] (got {n})")
    if (args.density is None) == (args.mass is None):
        raise ValueError("give --density (kg/m^3) or --mass (kg), one of the two")
    lengths = _floats(args.length, "length", n)
    radii = _floats(args.radius, "radius", n)
    springs = _springs(args.no_spring, n)
    if args.mass is not None:
        fig = Figure.from_masses(lengths, radii, _floats(args.mass, "mass", n), springs=springs)
    else:
        fig = Figure(lengths, radii, _floats(args.density, "density", n), springs=springs)
    out = write_model(fig, args.out)
    print(f"wrote {out}: {n} links, {sum(springs or ())} springs")
    return 0


def examples_command(args) -> int:
    """`stc-mj examples`: list the examples, or print one as a scenario file; exit 0."""
    if args.export:
        from ..scenario import example_scenario

        sys.stdout.write(example_scenario(args.export, mode=args.mode))
        return 0
    print(
        f"{'name':7} {'objective':10} {'q1,q2,q3 initial (deg)':24} {'N':>3} "
        f"{'thesis status':14} {'objective':>10} {'CPU s':>8} {'iter':>5}"
    )
    for ex in examples().values():
        angles = ",".join(f"{a:g}" for a in ex.initial_angles_deg)
        print(
            f"{ex.name:7} {ex.objective:10} {angles:24} {ex.partitions:>3} "
            f"{ex.thesis_status:14} {ex.thesis_objective:>10.5g} {ex.thesis_cpu_s:>8.2f} "
            f"{ex.thesis_iterations:>5}"
        )
    return 0
