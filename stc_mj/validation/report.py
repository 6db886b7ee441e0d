"""Writing a validation into a run folder: validation.json, replay.npz and the plots.

Every file is written to a temporary name in the folder and renamed over the old one only when
complete, so an interrupted validation never leaves a half-written file.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from ..solution import atomic_write
from .verdict import Validation


def replay_arrays(v: Validation) -> dict[str, np.ndarray]:
    r = v.replay
    return {
        "t": r.t,
        "planned": r.planned,
        "simulated": r.simulated,
        "deviation": r.deviation,
        "simulated_qpos": r.simulated_qpos,
        "simulated_qvel": r.simulated_qvel,
        "ctrl": r.ctrl,
        "interval_error": v.intervals.error,
        "omega_h": v.resolution.omega_h,
    }


def write_validation(v: Validation, run_dir: str | Path, *, plots: bool = True) -> list[Path]:
    """Write validation.json and replay.npz (thesis units: m, deg) and the plots."""
    run_dir = Path(run_dir)
    buf = io.BytesIO()
    np.savez(buf, **replay_arrays(v))
    atomic_write(run_dir / "replay.npz", buf.getvalue())
    atomic_write(run_dir / "validation.json", (json.dumps(v.to_dict(), indent=2) + "\n").encode())
    written = [run_dir / "validation.json", run_dir / "replay.npz"]
    if plots:
        from .plots import plot_validation

        for name, png in plot_validation(v).items():
            atomic_write(run_dir / name, png)
            written.append(run_dir / name)
    return written
