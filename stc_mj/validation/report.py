"""Writing a validation into a run folder: validation.json, replay.npz and the plots.

Every file is written to a temporary name in the folder and renamed over the old one only when
complete, so an interrupted validation never leaves a half-written file.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..runs import atomic_write
from .reference import Reference
from .verdict import Validation

if TYPE_CHECKING:
    from .refine import RefineCheck


def replay_arrays(v: Validation) -> dict[str, np.ndarray]:
    """The arrays of replay.npz (coordinates in m and deg, see Validation); with contact
    phases also contact_force, MuJoCo's floor force on each contact site in the stabilised
    replay ((nstep + 1, nsites, 3) N, world axes, at the times t), and contact_impulse, the
    impulse it applied over each physics step ((nstep, nsites, 3) N.s, as its integrator
    applied it)."""
    r = v.replay
    extra = {}
    if v.contact is not None:
        st = v.contact.stabilised
        extra = {"contact_force": st.site_force}
        if st.site_impulse is not None:
            extra["contact_impulse"] = st.site_impulse
    return extra | {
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


def validation_record(
    v: Validation, reference: Reference | None = None, refine: RefineCheck | None = None
) -> dict:
    """validation.json's content: the validation, the unpowered reference and the mesh
    refinement check when run."""
    d = v.to_dict()
    d["unpowered_reference"] = None if reference is None else reference.to_dict()
    d["refine_check"] = None if refine is None else refine.to_dict()
    return d


def write_validation(
    v: Validation,
    run_dir: str | Path,
    *,
    plots: bool = True,
    reference: Reference | None = None,
    refine: RefineCheck | None = None,
) -> list[Path]:
    """Write validation.json (with the unpowered reference, if given), replay.npz (m, deg)
    and the plots."""
    run_dir = Path(run_dir)
    buf = io.BytesIO()
    np.savez(buf, **replay_arrays(v))  # pyright: ignore[reportArgumentType]  # stub reads **arrays as allow_pickle
    atomic_write(run_dir / "replay.npz", buf.getvalue())
    record = json.dumps(validation_record(v, reference, refine), indent=2) + "\n"
    atomic_write(run_dir / "validation.json", record.encode())
    written = [run_dir / "validation.json", run_dir / "replay.npz"]
    if plots:
        from .plots import plot_validation

        for name, png in plot_validation(v).items():
            atomic_write(run_dir / name, png)
            written.append(run_dir / name)
    return written
