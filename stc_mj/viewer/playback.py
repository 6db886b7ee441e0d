"""Playback time -> pose, and the pure playback-state model shared by the viewer and renderer.

Times are trajectory (motion) seconds on [0, duration]. Poses are MuJoCo qpos (metres, radians;
relative hinge angles) and ctrl (the lamp: spring stiffness in N.m/rad), in MuJoCo order.

The planned pose between mesh points is the transcription's own interpolant
(`Transcription.sample`); at the nodes it is the stored node value exactly (the interpolant
reaches a node from the left only to the solver's defect tolerance, and floating-point time
arithmetic can miss a node by an ulp). The simulated pose is replay.npz's `simulated_qpos`
(MuJoCo units, one row per physics step) interpolated linearly in time.

Playback state: `PlaybackState` is a frozen record; `advance` and `handle_key` return a new one
and touch nothing else, so the key handling is tested without a window.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..runs import load_run as read_run
from ..solution import Solution
from ..transcription import get_transcription

FRAME_STEP = 1.0 / 60.0  # s of trajectory time per single-step key press
SPEED_MIN, SPEED_MAX = 1.0 / 16.0, 16.0  # playback speed, trajectory seconds per wall second
NODE_SNAP = 1e-12  # s: a time this close to a node gives the stored node value

# GLFW key codes, as mujoco.viewer's key_callback receives them.
KEY_SPACE, KEY_RIGHT, KEY_LEFT, KEY_DOWN, KEY_UP = 32, 262, 263, 264, 265
KEY_HOME, KEY_END, KEY_EQUAL, KEY_MINUS, KEY_L = 268, 269, 61, 45, 76
KEY_KP_ADD, KEY_KP_SUBTRACT = 334, 333

KEY_ACTIONS: dict[int, str] = {
    KEY_SPACE: "play_pause",
    KEY_RIGHT: "step_forward",
    KEY_LEFT: "step_back",
    KEY_HOME: "start",
    KEY_END: "end",
    KEY_EQUAL: "faster",
    KEY_KP_ADD: "faster",
    KEY_UP: "faster",
    KEY_MINUS: "slower",
    KEY_KP_SUBTRACT: "slower",
    KEY_DOWN: "slower",
    KEY_L: "toggle_loop",
}

KEYMAP: tuple[tuple[str, str], ...] = (
    ("Space", "play / pause (at the end without loop: restart)"),
    ("Right / Left", "while paused: one frame (1/60 s of motion) forward / back"),
    ("Home / End", "jump to the start / end of the motion"),
    ("+ or = / - (or Up / Down)", "play 2x faster / 2x slower (1/16x .. 16x)"),
    ("L", "toggle looping"),
)


def keymap_text() -> str:
    """The keymap as aligned lines, for the terminal and the README."""
    width = max(len(k) for k, _ in KEYMAP)
    return "\n".join(f"  {k:<{width}}  {a}" for k, a in KEYMAP)


# ----------------------------------------------------------------------------- poses


@dataclass(frozen=True, eq=False)
class ReplayPath:
    """The MuJoCo replay of a run: qpos (MuJoCo units) at the physics-step times t (s)."""

    t: np.ndarray  # (n,) increasing, 0 .. duration
    qpos: np.ndarray  # (n, nq)
    contact_force: np.ndarray | None = None  # (n, nsites, 3) N, world: MuJoCo's floor force


@dataclass(frozen=True, eq=False)
class Run:
    """A run folder loaded for playback: the solution and, if validated, its replay."""

    run_dir: Path
    solution: Solution
    replay: ReplayPath | None
    verdict: str = ""  # validation.json's verdict ('' when the run was not validated)

    @property
    def duration(self) -> float:
        """Length of the motion, s."""
        return float(self.solution.problem.duration)


def load_run(run_dir: str | Path) -> Run:
    """Read a run folder (solution.npz, summary.json and, when present, replay.npz)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"run folder not found: {run_dir}")
    for name in ("solution.npz", "summary.json"):
        if not (run_dir / name).is_file():
            raise FileNotFoundError(f"{run_dir} is not a run folder: it has no {name}")
    return run_in(run_dir, read_run(run_dir))


def run_in(folder: Path, sol: Solution) -> Run:
    """The Run of solution sol whose files (replay.npz, validation.json, when validated) are in
    folder: a loaded run folder, or the hidden one a writer is filling (viewer/report.py)."""
    return Run(folder, sol, _load_replay(folder / "replay.npz", sol), _verdict(folder))


def _verdict(run_dir: Path) -> str:
    """validation.json's verdict, '' without one (or an unreadable one)."""
    import json

    try:
        return str(json.loads((run_dir / "validation.json").read_text()).get("verdict", ""))
    except (OSError, ValueError, AttributeError):
        return ""


def _load_replay(path: Path, sol: Solution) -> ReplayPath | None:
    if not path.is_file():
        return None
    with np.load(path, allow_pickle=False) as z:
        if "t" not in z.files or "simulated_qpos" not in z.files:
            raise ValueError(f"{path} lacks the arrays t and simulated_qpos")
        t, q = np.asarray(z["t"], float), np.asarray(z["simulated_qpos"], float)
        f = np.asarray(z["contact_force"], float) if "contact_force" in z.files else None
    nq = sol.trajectory.qpos.shape[1]
    if t.ndim != 1 or t.size < 2 or q.shape != (t.size, nq) or np.any(np.diff(t) <= 0):
        raise ValueError(
            f"{path}: t must be increasing (n,) and simulated_qpos (n, {nq}); "
            f"got {t.shape} and {q.shape}"
        )
    nsite = 0 if sol.trajectory.contact_force is None else sol.trajectory.contact_force.shape[1]
    if f is not None and f.shape != (t.size, nsite, 3):
        raise ValueError(f"{path}: contact_force must be ({t.size}, {nsite}, 3); got {f.shape}")
    return ReplayPath(t, q, f)


def planned_pose(sol: Solution, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(qpos, ctrl) of the optimised motion at trajectory time(s) t in [0, duration] s.

    A float t gives (nq,), (nu,); an array of k times gives (k, nq), (k, nu). Between points
    this is the transcription's interpolant; at nodes, the stored node values exactly.
    """
    scalar = np.ndim(t) == 0
    times = np.atleast_1d(np.asarray(t, float))
    tr = get_transcription(sol.options.transcription)
    layout = sol.layout
    q, _, ctrl = tr.sample(layout, sol.trajectory.points(), times)
    traj = sol.trajectory
    node_t = traj.t[traj.is_node]
    j = np.clip(np.searchsorted(node_t, times), 1, node_t.size - 1)
    j = np.where(np.abs(node_t[j - 1] - times) <= np.abs(node_t[j] - times), j - 1, j)
    snap = np.abs(node_t[j] - times) <= NODE_SNAP
    rows = np.flatnonzero(traj.is_node)[j[snap]]
    q[snap], ctrl[snap] = traj.qpos[rows], traj.ctrl[rows]
    return (q[0], ctrl[0]) if scalar else (q, ctrl)


def simulated_pose(replay: ReplayPath, t: float | np.ndarray) -> np.ndarray:
    """qpos of the MuJoCo replay at time(s) t (s), linear between physics steps.

    Times outside the replay's span are refused (ValueError). NaN rows of a diverged replay
    propagate as NaN.
    """
    scalar = np.ndim(t) == 0
    times = np.atleast_1d(np.asarray(t, float))
    lo, hi = replay.t[0], replay.t[-1]
    if times.size and (times.min() < lo - 1e-12 or times.max() > hi + 1e-12):
        raise ValueError(f"replay times outside [{lo:g}, {hi:g}] s")
    q = np.column_stack([np.interp(times, replay.t, col) for col in replay.qpos.T])
    return q[0] if scalar else q


@dataclass(frozen=True, eq=False)
class Poses:
    """What is shown at times t: the main lamp, the ghost (None: no replay) and the controls.

    A diverged replay has non-finite rows. As the main lamp, the last finite pose is held there
    (held is True); as the ghost, the rows stay non-finite and the ghost is not drawn.
    """

    t: np.ndarray  # (k,) s
    main: np.ndarray  # (k, nq) qpos of the main lamp, finite
    ghost: np.ndarray | None  # (k, nq) qpos of the translucent lamp, the other path
    ctrl: np.ndarray  # (k, nu) planned controls
    held: np.ndarray  # (k,) bool: main holds an earlier pose (the replay is not finite here)


def poses_at(run: Run, t: float | np.ndarray, *, simulated: bool = False) -> Poses:
    """Main and ghost poses at times t: plan main + replay ghost, or (simulated) the reverse."""
    times = np.atleast_1d(np.asarray(t, float))
    plan, ctrl = planned_pose(run.solution, times)
    none = np.zeros(times.size, bool)
    if run.replay is None:
        if simulated:
            raise FileNotFoundError(
                f"{run.run_dir} has no replay.npz to show; run `stc-mj validate {run.run_dir}`"
            )
        return Poses(times, plan, None, ctrl, none)
    sim = simulated_pose(run.replay, times)
    if not simulated:
        return Poses(times, plan, sim, ctrl, none)
    sim, held = held_finite(sim, run.replay.qpos[0])
    return Poses(times, sim, plan, ctrl, held)


def held_finite(rows: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows with every non-finite row replaced by the last finite one before it, or by start
    where there is none; which rows were replaced): a diverged replay held where it last was."""
    held = ~np.all(np.isfinite(rows), axis=1)
    if not held.any():
        return rows, held
    last = np.maximum.accumulate(np.where(held, -1, np.arange(len(rows))))
    out = np.where(held[:, None], rows[np.maximum(last, 0)], rows)
    out[last < 0] = start
    return out, held


def frame_times(duration: float, fps: float) -> np.ndarray:
    """Video frame times: k / fps for k = 0 .. ceil(duration * fps), the last clipped to duration.

    So there are ceil(duration * fps) + 1 frames, the first at 0 and the last at duration.
    """
    return np.minimum(np.arange(frame_count(duration, fps)) / fps, duration)


def frame_count(duration: float, fps: float) -> int:
    """Number of video frames of a motion lasting duration s at fps: ceil(duration * fps) + 1."""
    _check_duration(duration)
    return math.ceil(duration * check_fps(fps) - 1e-9) + 1


def check_fps(fps: float) -> float:
    """fps must be a finite number in (0, 240] frames per second."""
    ok = isinstance(fps, numbers.Real) and not isinstance(fps, bool)
    if not (ok and math.isfinite(fps) and 0 < fps <= 240):
        raise ValueError(f"fps must be a number in (0, 240] frames per second (got {fps})")
    return float(fps)


# ----------------------------------------------------------------------------- playback state


@dataclass(frozen=True)
class PlaybackState:
    """Where playback is: t (s of motion), playing, speed (motion s per wall s), loop."""

    t: float = 0.0
    playing: bool = True
    speed: float = 1.0
    loop: bool = True


def advance(state: PlaybackState, wall_dt: float, duration: float) -> PlaybackState:
    """The state after wall_dt wall-clock seconds (>= 0) of a motion lasting duration s.

    Paused: unchanged. Playing: t moves by wall_dt * speed; past the end it wraps when looping,
    else it stops at duration and pauses.
    """
    if not (math.isfinite(wall_dt) and wall_dt >= 0):
        raise ValueError(f"wall_dt must be a finite number >= 0 s (got {wall_dt})")
    _check_duration(duration)
    if not state.playing:
        return state
    t = state.t + wall_dt * state.speed
    if t < duration:
        return dataclasses.replace(state, t=t)
    if state.loop:
        return dataclasses.replace(state, t=math.fmod(t, duration))
    return dataclasses.replace(state, t=duration, playing=False)


def handle_key(
    state: PlaybackState, key: int, duration: float, step: float = FRAME_STEP
) -> PlaybackState:
    """The state after pressing GLFW key code `key` (see KEYMAP); other keys change nothing."""
    _check_duration(duration)
    action = KEY_ACTIONS.get(key)
    r = dataclasses.replace
    if action == "play_pause":
        if not state.playing and not state.loop and state.t >= duration:
            return r(state, t=0.0, playing=True)
        return r(state, playing=not state.playing)
    if action in ("step_forward", "step_back"):
        if state.playing:
            return state
        dt = step if action == "step_forward" else -step
        return r(state, t=min(max(state.t + dt, 0.0), duration))
    if action == "start":
        return r(state, t=0.0)
    if action == "end":
        return r(state, t=duration)
    if action == "faster":
        return r(state, speed=min(state.speed * 2.0, SPEED_MAX))
    if action == "slower":
        return r(state, speed=max(state.speed / 2.0, SPEED_MIN))
    if action == "toggle_loop":
        return r(state, loop=not state.loop)
    return state


def _check_duration(duration: float) -> None:
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a finite number > 0 s (got {duration})")
