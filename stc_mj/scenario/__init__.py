"""Scenario files (TOML): a problem written by a person, checked field by field at load.

    name = "my jump"             # free text
    model = "lamp.xml"           # optional; relative to this file; default the packaged lamp;
                                 # "pkg:dm_control/suite/acrobot.xml": a file inside an
                                 # installed Python package
    duration = 2.0               # s, > 0
    partitions = 32              # integer in [2, 4096]
    objective = "power"          # power | base_path | com_path | "com_path + 0.1*power"
    guess = "auto"               # auto | linear | base_path | com_path | ballistic | rollout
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
    [contact]                    # contact with the floor and [[phases]]: see scenario/contact.py
    sites = ["heel", "toe"]      # (friction, floor, clearance, landing = "at_rest" | "impact")
    [rollout]                    # guess "rollout": MuJoCo simulates this control schedule, rows
    ctrl = [[0.0, 1.0, 2.0]]     # t (s), then one control per actuator, held until the next row
    [solver]
    max_iter = 1000
    tol = 1e-6
    hessian = "auto"             # auto (= exact) | exact | limited-memory
    [solver.ipopt]               # passed to IPOPT as given
    mu_init = 1e-9

Every error names the file, the field, what is accepted and the value received; an unknown key
also names the closest valid one.
"""

from .export import example_scenario
from .load import load_scenario, scenario_problem
from .reader import ScenarioError, resolve_model_path

__all__ = [
    "ScenarioError",
    "example_scenario",
    "load_scenario",
    "resolve_model_path",
    "scenario_problem",
]
