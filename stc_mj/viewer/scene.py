"""Extra geoms for an mjvScene: a translucent ghost lamp and base-point traces; the side camera.

Shared by the interactive viewer (drawn into `Handle.user_scn`) and the offscreen renderer
(appended to the renderer's scene after `mjv_updateScene`). All positions are world-frame metres
(MuJoCo's x forward, z up; the lamp moves in the x-z plane at y = 0). Colours are RGBA in 0..1:
green is the optimised plan, magenta the MuJoCo replay, in the ghost and the traces alike
(colours the lamp's own red, blue and yellow links do not use).

The ghost is three capsules between the sites base, tip1, tip2 and tip3, placed with
`mj_kinematics` on a scratch MjData (the scene's own MjData keeps the main lamp). The traces of
the base point are line segments (widths in pixels).

Any other model (without the lamp's four sites) gets as its ghost its own moving geoms, tinted
and translucent, and the trace of one point: the problem's path_point, else its last site on a
moving body, else the centre of mass of its last body. The camera frames the moving geoms.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from ..dynamics.kinematics import moving_bodies
from ..model import actuator_names, controls_are_stiffness
from .colours import PLAN_RGBA, REPLAY_RGBA
from .playback import Run, planned_pose, poses_at, simulated_pose

SITES = ("base", "tip1", "tip2", "tip3")  # the lamp's chain, base point first
LINE_GAIN = 0.5  # line geoms take the lights' full diffuse colour: ~2x with the lamp's lights


@dataclass(frozen=True)
class Style:
    """Sizes (m) and colours of the extra geoms."""

    ghost_alpha: float = 0.35
    ghost_radii: tuple[float, float, float] = (0.03, 0.0105, 0.017)  # links 1, 2, 3
    plan_trace_px: float = 5.0  # line widths in pixels: the plan's wider, so that where the
    replay_trace_px: float = 2.0  # two coincide the plan shows as a border round the replay
    trace_points: int = 200  # samples along the plan's trace (segments = trace_points - 1)
    max_replay_points: int = 2100  # the replay's trace uses its physics steps, thinned to this
    replay_trace_dy: float = -0.01  # m: the replay's trace is drawn this far off the plane
    # (towards the default camera) so that the plan's line does not hide it by depth fighting


def site_ids(model: mujoco.MjModel, names: Sequence[str] = SITES) -> np.ndarray:
    """Ids of the named sites; ValueError naming any the model lacks."""
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, n) for n in names]
    missing = [n for n, i in zip(names, ids, strict=True) if i < 0]
    if missing:
        raise ValueError(f"the model lacks the site(s) {missing}; the ghost needs {list(names)}")
    return np.array(ids)


def chain_points(
    model: mujoco.MjModel, data: mujoco.MjData, qpos: np.ndarray, ids: np.ndarray
) -> np.ndarray:
    """World positions (len(ids), 3) of the sites at qpos; runs mj_kinematics on data."""
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    return data.site_xpos[ids].copy()


def is_lamp_like(model: mujoco.MjModel) -> bool:
    """The model has the lamp's four chain sites (the capsule ghost and base trace)."""
    return all(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, n) >= 0 for n in SITES)


def trace_point(model: mujoco.MjModel, name: str | None = None) -> tuple[str, int]:
    """("site" or "body", id) of the traced point (see module docstring)."""
    if name:
        for kind, obj in (("site", mujoco.mjtObj.mjOBJ_SITE), ("body", mujoco.mjtObj.mjOBJ_BODY)):
            i = mujoco.mj_name2id(model, obj, name)
            if i >= 0:
                return kind, i
    if is_lamp_like(model):
        return "site", int(site_ids(model)[0])
    moving = moving_bodies(model)
    sites = [s for s in range(model.nsite) if int(model.site_bodyid[s]) in moving]
    if sites:
        return "site", sites[-1]
    return "body", moving[-1] if moving else 0


def point_paths(model: mujoco.MjModel, qpos_rows: np.ndarray, point: tuple[str, int]) -> np.ndarray:
    """World positions (k, 3) of the point (from trace_point) for k poses; NaN where not finite."""
    data = mujoco.MjData(model)
    out = np.full((len(qpos_rows), 3), np.nan)
    kind, i = point
    for k, q in enumerate(qpos_rows):
        if np.all(np.isfinite(q)):
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            out[k] = data.site_xpos[i] if kind == "site" else data.xipos[i]
    return out


def frame_points(model: mujoco.MjModel, qpos_rows: np.ndarray) -> np.ndarray:
    """Points the camera must see over the poses (k, nq): the lamp's chain sites, or every moving
    geom's centre and the ends of its bounding sphere along x and z."""
    if is_lamp_like(model):
        return chain_paths(model, qpos_rows)
    data = mujoco.MjData(model)
    geoms = [g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in moving_bodies(model)]
    out = []
    for q in qpos_rows:
        if not np.all(np.isfinite(q)):
            continue
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        for g in geoms:
            c, r = data.geom_xpos[g], float(model.geom_rbound[g])
            out.extend([c, c + (r, 0, 0), c - (r, 0, 0), c + (0, 0, r), c - (0, 0, r)])
    return np.array(out).reshape(-1, 3)


class Ghost:
    """Draws a pose translucently into a scene: the lamp's capsules, or the model's own moving
    geoms tinted (any other model); on a scratch MjData."""

    def __init__(self, model: mujoco.MjModel, style: Style = Style()):
        self.model, self.style = model, style
        self.data = mujoco.MjData(model)
        self.ids = site_ids(model) if is_lamp_like(model) else None
        self.option, self.perturb = mujoco.MjvOption(), mujoco.MjvPerturb()

    def draw(self, scene: mujoco.MjvScene, qpos: np.ndarray, rgba: Sequence[float]) -> int:
        """Append the ghost at qpos; returns the number of geoms added (0 if not finite)."""
        if not np.all(np.isfinite(qpos)):
            return 0
        if self.ids is not None:
            points = chain_points(self.model, self.data, qpos, self.ids)
            return add_ghost(scene, points, rgba, self.style)
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        first = scene.ngeom
        cat = int(mujoco.mjtCatBit.mjCAT_DYNAMIC)
        mujoco.mjv_addGeoms(self.model, self.data, self.option, self.perturb, cat, scene)
        for k in range(first, scene.ngeom):
            scene.geoms[k].rgba[:] = (*rgba[:3], self.style.ghost_alpha)
            scene.geoms[k].category = mujoco.mjtCatBit.mjCAT_DECOR
        return scene.ngeom - first


def chain_paths(model: mujoco.MjModel, qpos_rows: np.ndarray) -> np.ndarray:
    """Site positions (k, len(SITES), 3) for k poses (k, nq), on a scratch MjData.

    Rows with non-finite qpos (a diverged replay) give NaN.
    """
    data, ids = mujoco.MjData(model), site_ids(model)
    out = np.full((len(qpos_rows), len(ids), 3), np.nan)
    for k, q in enumerate(qpos_rows):
        if np.all(np.isfinite(q)):
            out[k] = chain_points(model, data, q, ids)
    return out


def add_connector(
    scene: mujoco.MjvScene,
    kind: mujoco.mjtGeom,
    p0: np.ndarray,
    p1: np.ndarray,
    width: float,
    rgba: Sequence[float],
) -> bool:
    """Append a connector geom from p0 to p1 (world m); False (nothing added) if the scene is
    full or a point is not finite.

    kind: mjGEOM_CAPSULE (width = radius in m) or mjGEOM_LINE (width in pixels; lines are far
    cheaper to render than hundreds of capsules, which also cast shadows).
    """
    if scene.ngeom >= scene.maxgeom or not (np.all(np.isfinite(p0)) and np.all(np.isfinite(p1))):
        return False
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(
        g, kind, np.zeros(3), np.zeros(3), np.eye(3).ravel(), np.asarray(rgba, np.float32)
    )
    mujoco.mjv_connector(g, kind, width, np.asarray(p0, float), np.asarray(p1, float))
    g.category = mujoco.mjtCatBit.mjCAT_DECOR
    scene.ngeom += 1
    return True


def add_ghost(
    scene: mujoco.MjvScene, points: np.ndarray, rgba: Sequence[float], style: Style = Style()
) -> int:
    """Capsules between consecutive chain points (len(SITES), 3); returns how many were added."""
    color = (*rgba[:3], style.ghost_alpha)
    capsule = mujoco.mjtGeom.mjGEOM_CAPSULE
    return sum(
        add_connector(scene, capsule, points[i], points[i + 1], style.ghost_radii[i], color)
        for i in range(len(points) - 1)
    )


def add_polyline(
    scene: mujoco.MjvScene, points: np.ndarray, width_px: float, rgba: Sequence[float]
) -> int:
    """Line segments (width in pixels) along points (k, 3), skipping non-finite ones.

    The line's rgb is scaled by LINE_GAIN so that, lit, it shows about the colour asked for.
    """
    line = mujoco.mjtGeom.mjGEOM_LINE
    lit = (*(LINE_GAIN * c for c in rgba[:3]), rgba[3])
    return sum(
        add_connector(scene, line, points[i], points[i + 1], width_px, lit)
        for i in range(len(points) - 1)
    )


@dataclass(frozen=True, eq=False)
class Overlay:
    """What is drawn besides the model's own lamp, precomputed once per run.

    planned_base / simulated_base: (k, 3) world positions of the base site along the plan and
    along the replay (None without replay.npz). ghost_rgba: colour of the ghost lamp, which
    shows the path the main lamp does not (the replay, or with --simulated the plan).
    """

    planned_base: np.ndarray
    simulated_base: np.ndarray | None
    ghost_rgba: tuple[float, float, float, float]
    style: Style = Style()


def make_overlay(
    run: Run, model: mujoco.MjModel, *, simulated: bool = False, style: Style = Style()
) -> Overlay:
    """Base-point traces: the plan at style.trace_points times, the replay at its own physics
    steps (every k-th, so at most style.max_replay_points, the last always kept) so that
    fast oscillations of an unresolved replay are not aliased away."""
    times = np.linspace(0.0, run.duration, style.trace_points)
    point = trace_point(model, run.solution.problem.path_point)
    planned = point_paths(model, planned_pose(run.solution, times)[0], point)
    sim = None
    if run.replay is not None:
        q = run.replay.qpos
        k = -(-len(q) // style.max_replay_points)
        rows = np.unique(np.r_[np.arange(0, len(q), k), len(q) - 1])
        sim = point_paths(model, q[rows], point)
    return Overlay(planned, sim, PLAN_RGBA if simulated else REPLAY_RGBA, style)


def draw_overlay(scene: mujoco.MjvScene, overlay: Overlay, ghost_points: np.ndarray | None) -> None:
    """Append the traces and (if given, (len(SITES), 3)) the ghost lamp to scene."""
    style = overlay.style
    add_polyline(scene, overlay.planned_base, style.plan_trace_px, PLAN_RGBA)
    if overlay.simulated_base is not None:
        shifted = overlay.simulated_base + np.array([0.0, style.replay_trace_dy, 0.0])
        add_polyline(scene, shifted, style.replay_trace_px, REPLAY_RGBA)
    if ghost_points is not None:
        add_ghost(scene, ghost_points, overlay.ghost_rgba, overlay.style)


def control_labels(model: mujoco.MjModel) -> tuple[list[str], str]:
    """Names and unit of the controls in the overlay: the springs' k1, k2.. in N.m/rad (the
    lamp, a [figure]), or any other model's actuator names (ctrl in the actuators' own units)."""
    if controls_are_stiffness(model):
        return [f"k{j + 1}" for j in range(model.nu)], " N.m/rad"
    return list(actuator_names(model)), ""


def body_word(model: mujoco.MjModel) -> str:
    """How the legend calls the drawn model: "lamp" (the lamp's four sites) or "model"."""
    return "lamp" if is_lamp_like(model) else "model"


def status_text(
    t: float,
    ctrl: np.ndarray,
    actuators: Sequence[str] = ("k1", "k2"),
    *,
    held: bool = False,
    unit: str = " N.m/rad",
    phase: str = "",
) -> tuple[str, str]:
    """Overlay columns (labels, values): time in s, the contact phase (if the motion has
    phases: `phases.phase_at`) and the planned controls (the lamp's stiffnesses in N.m/rad).

    held: the replay is not finite at t (it diverged) and the model shows an earlier pose.
    """
    labels = ["t"] + (["phase"] if phase else []) + [f"{a}" for a in actuators]
    values = [f"{t:6.3f} s"] + ([phase] if phase else []) + [f"{k:8.3f}{unit}" for k in ctrl]
    if held:
        labels.append("replay")
        values.append("not finite (diverged): last finite pose held")
    return "\n".join(labels), "\n".join(values)


def legend_text(
    *,
    simulated: bool,
    has_replay: bool,
    ghost: bool = True,
    body: str = "lamp",
    forces: bool = False,
    verdict: str = "",
) -> str:
    """Two lines saying which lamp (body: "model" for other models) and which trace is which;
    forces: a third saying what the floor-force arrows are (`forces.ContactArrows`); verdict:
    MuJoCo's verdict on the run, a last line."""
    plan, replay = "optimised plan (green", "MuJoCo replay (magenta"
    arrows = ""
    if forces:
        arrows = "\narrows: floor force, plan green" + (", MuJoCo magenta" if has_replay else "")
    if verdict:
        arrows += f"\nverdict: {verdict}"
    if not has_replay:
        return f"{body}: {plan} trace)\nno replay.npz: no MuJoCo replay shown{arrows}"
    main, other = (replay, plan) if simulated else (plan, replay)
    if ghost:
        return f"{body}: {main} trace)\nghost: {other}){arrows}"
    return f"{body}: {main} trace)\n{other} trace){arrows}"


# ----------------------------------------------------------------------------- camera


@dataclass(frozen=True)
class CameraView:
    """A free camera: lookat (world m), distance (m), azimuth and elevation (deg, MuJoCo's)."""

    lookat: tuple[float, float, float]
    distance: float
    azimuth: float = 90.0  # looking along +y: world x runs left to right
    elevation: float = -5.0  # slightly from above
    track_body: int = -1  # >= 0: MuJoCo's tracking camera, lookat the body's subtree centre of mass

    def apply(self, cam: mujoco.MjvCamera) -> mujoco.MjvCamera:
        """Make cam this camera (in place) and return it: free, or tracking track_body."""
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.fixedcamid = -1
        cam.trackbodyid = -1
        if self.track_body >= 0:
            cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            cam.trackbodyid = self.track_body
        cam.lookat[:] = self.lookat
        cam.distance = self.distance
        cam.azimuth = self.azimuth
        cam.elevation = self.elevation
        return cam


def fit_camera(
    points: np.ndarray,
    aspect: float,
    fovy_deg: float = 45.0,
    *,
    elevation: float = -5.0,
    margin: float = 1.15,
    min_half_extent: float = 0.3,
    max_half_extent: float = 20.0,
) -> CameraView:
    """Side camera (azimuth 90) framing points (..., 3): lookat at their bounding box's centre.

    aspect = width / height of the image; fovy_deg the model's vertical field of view
    (model.vis.global_.fovy). Non-finite points are ignored; half extents are clamped to
    [min_half_extent, max_half_extent] m so a single pose or a diverged replay still frames.
    """
    p = np.asarray(points, float).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    if p.size == 0:
        p = np.zeros((1, 3))
    lo, hi = p.min(axis=0), p.max(axis=0)
    centre = (lo + hi) / 2
    hx, hy, hz = np.clip((hi - lo) / 2, min_half_extent, max_half_extent)
    e = math.radians(elevation)
    vertical = hz * math.cos(e) + hy * abs(math.sin(e))
    depth = hy * math.cos(e) + hz * abs(math.sin(e))
    tan_y = math.tan(math.radians(fovy_deg) / 2)
    d = margin * max(hx / (aspect * tan_y), vertical / tan_y) + depth
    cx, cy, cz = (float(c) for c in centre)
    return CameraView((cx, cy, cz), float(d), 90.0, float(elevation))


def main_poses(run: Run, simulated: bool, n: int = 101) -> np.ndarray:
    """(n, nq) the main figure's poses at n times over the motion: the plan's, or the replay's."""
    times = np.linspace(0.0, run.duration, n)
    if simulated and run.replay is not None:
        return simulated_pose(run.replay, times)
    return planned_pose(run.solution, times)[0]


def tracked_body(model: mujoco.MjModel) -> int:
    """The body a tracking camera follows: the root of the moving bodies (its subtree is the
    whole moving figure); -1 when nothing moves or several trees do."""
    roots = {int(model.body_rootid[b]) for b in moving_bodies(model)}
    return roots.pop() if len(roots) == 1 else -1


def tracking_camera(
    run: Run, model: mujoco.MjModel, aspect: float, *, simulated: bool = False
) -> CameraView:
    """A camera that follows the main figure (MuJoCo's tracking camera on its root body's
    subtree centre of mass) at one distance for the whole motion: the largest extent of any
    pose about its centre of mass fits the frame, so the figure stays large in every frame
    however far it jumps. Falls back to run_camera when no single tree moves."""
    body = tracked_body(model)
    if body < 0:
        return run_camera(run, model, aspect, simulated=simulated)
    rows = main_poses(run, simulated)
    other = other_poses(run, simulated, len(rows))
    keep = np.all(np.isfinite(rows), axis=1)
    rows = rows[keep]
    extents = frame_points(model, rows).reshape(len(rows), -1, 3)  # the same count per pose
    data = mujoco.MjData(model)
    moving = list(moving_bodies(model))
    about, centres = [], []
    for q, pts in zip(rows, extents, strict=True):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        # the geoms' extents, and every moving body's centre of mass (a body may have no geom)
        about.append(np.vstack([pts, data.xipos[moving]]) - data.subtree_com[body])
        centres.append(data.subtree_com[body].copy())
    rel = np.concatenate(about) if about else np.zeros((1, 3))
    half = np.abs(rel).max(axis=0)  # the box about the centre of mass every pose fits in
    if other is not None and centres:
        # The ghost (the other motion) is framed too, about the main figure's centre of mass,
        # up to GHOST_FRAME times the figure's own box: a replay that tumbles away leaves the
        # frame rather than shrink the figure below a quarter of it.
        ghost = _ghost_offsets(model, other[keep], np.array(centres))
        if ghost.size:
            half = np.minimum(np.maximum(half, np.abs(ghost).max(axis=0)), GHOST_FRAME * half)
    box = np.array([-half, half])
    fovy = float(model.vis.global_.fovy)
    view = fit_camera(box, aspect, fovy, min_half_extent=0.05)
    return dataclasses.replace(view, track_body=body)


GHOST_FRAME = 1.6  # the tracking camera frames the ghost up to this times the figure's box


def other_poses(run: Run, simulated: bool, n: int = 101) -> np.ndarray | None:
    """(n, nq) the ghost's poses at the times of main_poses: the replay beside the plan, the
    plan beside the replay; None without a replay."""
    if run.replay is None:
        return None
    return poses_at(run, np.linspace(0.0, run.duration, n), simulated=simulated).ghost


def _ghost_offsets(model: mujoco.MjModel, rows: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """The ghost's frame points at each pose (k, nq) relative to the main figure's centre of
    mass at the same time (k, 3); poses that are not finite (a diverged replay) are left out."""
    ok = np.all(np.isfinite(rows), axis=1)
    if not ok.any():
        return np.zeros((0, 3))
    pts = frame_points(model, rows[ok]).reshape(int(ok.sum()), -1, 3)
    return (pts - centres[ok][:, None, :]).reshape(-1, 3)


def run_camera(
    run: Run, model: mujoco.MjModel, aspect: float, *, simulated: bool = False
) -> CameraView:
    """The fixed camera: frames every site of the main lamp over the whole motion."""
    rows = main_poses(run, simulated)
    points = frame_points(model, rows)
    elevation = -5.0
    if not is_lamp_like(model):
        data, moving = mujoco.MjData(model), moving_bodies(model)
        centres = []
        for q in rows:
            if np.all(np.isfinite(q)):
                data.qpos[:] = q
                mujoco.mj_kinematics(model, data)
                centres.extend(data.xipos[moving])
        if centres:
            spread = np.ptp(np.array(centres), axis=0)
            if spread[2] < 0.1 * min(spread[0], spread[1]):  # motion in a horizontal plane
                elevation = -89.0  # seen from above: x to the right, y up
    fovy = float(model.vis.global_.fovy)
    return fit_camera(points, aspect, fovy, elevation=elevation)
