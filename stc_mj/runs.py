"""Run folders on disk: plain .npz + JSON + the model's own copy, written atomically.

A run folder holds:
  solution.npz  t (n,), qpos (n, nq), qvel (n, nv), qacc (n, nv), ctrl (n, nu) at every mesh point
                (collocation midpoints included, in time order), is_node (n,) and
                dynamics_enforced (n,) booleans. MuJoCo order and units. No pickle.
  summary.json  the problem, the options, the outcome, which points carry the dynamics, and the
                SHA-256 of solution.npz and model.mjb.
  model.mjb     the model exactly as solved (MuJoCo's binary: meshes and assets inside).
  model.xml     the same model as MJCF text (MuJoCo's writer: readable, portable, not bit-exact).
  table.csv     the thesis's table format at the nodes: t, coordinates (m, deg), controls.
  iterations.csv  IPOPT's record per iteration: objective, primal / dual infeasibility, mu,
                step size and lengths, line-search trials (when CasADi collected it; older
                run folders call it ipopt_history.csv).
  meta.json     where the run came from: stc_mj, MuJoCo, CasADi, NumPy and Python versions,
                the platform, the host's CPU count, the command line, when the solve started
                and when the folder was written (UTC), and the SHA-256 of model.mjb and
                solution.npz. summary.json keeps the same record as `provenance`.
Everything that reads a run (validate, plot, render, view) uses the folder's own model, so a run
folder moved, copied or sent to another machine still works; model.xml is the fallback when
model.mjb cannot be read (another MuJoCo version).
"""

from __future__ import annotations

import contextlib
import csv
import errno
import hashlib
import io
import json
import os
import shutil
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .folders import (
    MANIFEST,
    RUN,
    OutputError,
    check_output,
    install,
    is_incomplete,
    output_lock,
    temporary_sibling,
    verify_manifest,
    write_manifest,
)
from .model import Model, load_model
from .options import SolveOptions
from .problem import Problem
from .solution import ARRAYS, Solution, Trajectory

_OPTION_KEYS = ("partitions", "transcription", "backend", "hessian", "guess", "max_iter", "tol")


def table_csv(sol: Solution) -> str:
    """The thesis's table format at the nodes: t_s, coordinates (_m, _deg), controls (k1.. in
    N.m/rad when the controls are stiffnesses, else ctrl_<actuator>)."""
    model = sol.model
    coords = model.coordinates
    tab = sol.trajectory.node_table(coords)
    header = ["t_s"] + [
        f"{c}_deg" if a else f"{c}_m" for c, a in zip(coords.names, coords.is_angle, strict=True)
    ]
    if model.controls_are_stiffness:
        header += [f"k{j + 1}_Nm_per_rad" for j in range(model.mj.nu)]
    else:
        header += [f"ctrl_{name}" for name in model.actuator_names]
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(header)
    for row in tab:
        w.writerow([f"{x:.10g}" for x in row])
    return out.getvalue()


def default_mode(directory: bool = False) -> int:
    """The permissions a plain open() or mkdir() would give under the current umask
    (tempfile's mkstemp/mkdtemp use owner-only 0600/0700, which would hide results)."""
    umask = os.umask(0)
    os.umask(umask)
    return (0o777 if directory else 0o666) & ~umask


def atomic_write(path: Path, data: bytes) -> None:
    """Write bytes to path via a temporary file in the same folder, renamed when complete."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, default_mode())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_run(
    sol: Solution,
    run_dir: str | Path,
    *,
    overwrite: bool = False,
    extra: Callable[[Path], object] | None = None,
    summary_extra: dict | None = None,
    lock: bool = True,
) -> Path:
    """Write a run folder atomically: into a hidden sibling, then swapped into place.

    extra(folder) may add files (e.g. the validation) before the swap; summary_extra adds keys
    to summary.json. An existing run is replaced only with overwrite, and only once the new
    folder is complete; a folder that is not a run of stc_mj is never replaced (folders.py).
    lock: take the folder's lock here (False: the caller holds it, as the CLI does for the
    whole solve). Raises folders.OutputError (a PermissionError) for a refused or unwritable
    output.
    """
    run_dir = Path(run_dir)
    check_output(run_dir, overwrite=overwrite, kind=RUN)
    with output_lock(run_dir) if lock else contextlib.nullcontext():
        check_output(run_dir, overwrite=overwrite, kind=RUN)  # as it is now, under the lock

        def fill(tmp: Path) -> None:
            _write_files(sol, tmp, summary_extra)
            if extra is not None:
                extra(tmp)

        _install_new(run_dir, fill)
    return run_dir


def update_run(run_dir: str | Path, extra: Callable[[Path], object], *, lock: bool = True) -> Path:
    """Add or replace files of an existing run folder as one set: the folder is copied to a
    hidden sibling, extra(copy) writes into it, the manifest is renewed and the copy swapped in
    (a reader sees the old set or the new one, never a mix)."""
    run_dir = Path(run_dir)
    with output_lock(run_dir) if lock else contextlib.nullcontext():
        load_run(run_dir)  # refuse a damaged or changed folder before adding to it

        def fill(tmp: Path) -> None:
            for p in run_dir.iterdir():
                if p.is_file() and not p.name.startswith("."):
                    shutil.copy2(p, tmp / p.name)
            extra(tmp)

        _install_new(run_dir, fill)
    return run_dir


def _install_new(run_dir: Path, fill: Callable[[Path], object]) -> None:
    """fill() a hidden sibling, add its manifest and swap it in; on any failure or interrupt
    the sibling is removed and run_dir is as it was."""
    with _writing(run_dir):
        tmp = temporary_sibling(run_dir)
        try:
            fill(tmp)
            write_manifest(tmp, RUN)
            install(tmp, run_dir)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise


@contextlib.contextmanager
def _writing(run_dir: Path):
    """Turn a full disk, a read-only file system or a permission error into OutputError."""
    try:
        yield
    except OSError as exc:
        if isinstance(exc, PermissionError) or exc.errno in _OUTPUT_ERRNOS:
            raise OutputError(
                f"output folder {run_dir} cannot be written: {exc.strerror or exc}"
            ) from None
        raise


# solution.npz's arrays of landings with an impact (Trajectory's fields of the same names)
IMPACT_ARRAYS = ("impact_index", "qvel_pre_impact", "qacc_pre_impact", "impulse")

_OUTPUT_ERRNOS = {errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EDQUOT, errno.EPERM}


def _write_files(sol: Solution, tmp: Path, summary_extra: dict | None) -> None:
    tr = sol.trajectory
    arrays = {k: getattr(tr, k) for k in ARRAYS}
    if tr.contact_force is not None:  # (points, sites, 3) N, world axes
        arrays["contact_force"] = tr.contact_force
    for k in IMPACT_ARRAYS:  # landings with an impact (the point indices stored as floats)
        if getattr(tr, k) is not None:
            arrays[k] = np.asarray(getattr(tr, k), float)
    arrays.update({f"nlp_{k}": v for k, v in (sol.nlp or {}).items()})
    np.savez(tmp / "solution.npz", **arrays)  # pyright: ignore[reportArgumentType]
    digest = hashlib.sha256((tmp / "solution.npz").read_bytes()).hexdigest()
    (tmp / "model.mjb").write_bytes(sol.model.mjb)
    if sol.model.xml:
        (tmp / "model.xml").write_text(sol.model.xml)
    summary = (
        sol.summary()
        | (summary_extra or {})
        | {"solution_sha256": digest, "model_sha256": sol.model.digest}
    )
    summary["provenance"] = meta = provenance()
    (tmp / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    meta = meta | {
        "started_utc": sol.started_utc or None,
        "model_sha256": sol.model.digest,
        "solution_sha256": digest,
    }
    (tmp / META).write_text(json.dumps(meta, indent=2) + "\n")
    (tmp / "table.csv").write_text(table_csv(sol))
    if sol.ipopt_history:
        (tmp / ITERATIONS).write_text(history_csv(sol.ipopt_history))


META = "meta.json"
ITERATIONS = "iterations.csv"  # IPOPT's history; ipopt_history.csv in older run folders


def iterations_csv(run_dir: Path) -> Path | None:
    """The run folder's IPOPT history file (either name), None if it has none."""
    for name in (ITERATIONS, "ipopt_history.csv"):
        if (Path(run_dir) / name).is_file():
            return Path(run_dir) / name
    return None


def provenance() -> dict[str, Any]:
    """Where a run came from: package versions, platform, CPU count, UTC time, command line."""
    import datetime
    import platform
    import sys

    import casadi
    import mujoco

    from . import __version__

    return {
        "stc_mj": __version__,
        "mujoco": mujoco.__version__,
        "casadi": casadi.CasadiMeta.version(),
        "numpy": np.__version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "host_cpu_count": os.cpu_count(),
        "written_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "command_line": list(sys.argv),
    }


def history_csv(history: dict[str, np.ndarray]) -> str:
    """iterations.csv: a row per IPOPT iteration (0 = the starting point)."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    names = list(history)
    w.writerow(["iteration", *names])
    for i, row in enumerate(zip(*(history[n] for n in names), strict=True)):
        w.writerow([i, *(f"{x:.9g}" for x in row)])
    return out.getvalue()


def check_writable(run_dir: Path, *, overwrite: bool, kind: str = RUN) -> None:
    """Refuse, before any work, an output folder that must not be written (folders.py)."""
    check_output(Path(run_dir), overwrite=overwrite, kind=kind)


def _damaged(path: Path, why: str) -> ValueError:
    return ValueError(f"{path} is damaged or not a run file ({why})")


def _run_model(run_dir: Path, summary: dict[str, Any]) -> Model:
    """The run's own model: model.mjb (exact; checked against summary.json), else model.xml;
    a run of format 1 (no copy) names its model file in the problem."""
    mjb, xml = run_dir / "model.mjb", run_dir / "model.xml"
    if mjb.is_file():
        data = mjb.read_bytes()
        digest = summary.get("model_sha256")
        if digest is not None and hashlib.sha256(data).hexdigest() != digest:
            raise _damaged(mjb, "its checksum differs from summary.json's: changed after writing")
        source = (summary.get("problem", {}).get("model") or {}).get("source", str(mjb))
        model = Model(data, xml.read_text() if xml.is_file() else "", source)
        try:
            model.written  # noqa: B018  # compile: another MuJoCo version's binary fails here
            return model
        except ValueError:
            pass  # the MJCF text below
    if xml.is_file():
        return load_model(xml)
    if summary.get("format_version", 1) == 1:
        path = summary["problem"].get("model_path")
        return load_model(path)  # None: the packaged lamp
    raise FileNotFoundError(f"{run_dir} is not a complete run folder: model.mjb missing")


_OUTCOME_KEYS = (
    "status",
    "ipopt_status",
    "message",
    "iterations",
    "objective",
    "max_constraint_violation",
    "worst_constraint",
    "max_dynamics_residual",
    "solve_seconds",
)


def load_run(run_dir: str | Path) -> Solution:
    """Load a run folder written by save_run (no pickle); refuse a damaged or changed one."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"run folder not found: {run_dir}")
    if is_incomplete(run_dir):
        raise ValueError(
            f"{run_dir} is a writer's temporary folder (incomplete or replaced), not a result"
        )
    spath, npath = run_dir / "summary.json", run_dir / "solution.npz"
    for f in (spath, npath):
        if not f.is_file():
            raise FileNotFoundError(f"{run_dir} is not a complete run folder: {f.name} missing")
    legacy = not (run_dir / MANIFEST).exists()
    if not legacy:
        verify_manifest(run_dir)
    summary, problem, options, fields = _read_summary(run_dir, spath)
    digest = summary.get("solution_sha256")
    if legacy and (summary.get("format_version") != 1 or not digest):
        raise ValueError(f"{run_dir} is not a complete run folder: {MANIFEST} missing")
    tr, nlp = _read_arrays(npath, digest)
    _check_arrays(npath, tr, problem)
    return Solution(
        problem=problem,
        options=options,
        status=fields["status"],
        ipopt_status=fields["ipopt_status"],
        message=fields["message"],
        iterations=int(fields["iterations"]),
        objective=float(fields["objective"]),
        max_constraint_violation=float(fields["max_constraint_violation"]),
        worst_constraint=fields["worst_constraint"],
        max_dynamics_residual=float(fields["max_dynamics_residual"]),
        solve_seconds=float(fields["solve_seconds"]),
        trajectory=tr,
        objective_node_sum=float(summary.get("objective_node_sum", float("nan"))),
        objective_regulariser=float(summary.get("objective_regulariser", 0.0)),
        ctrl_rate_weight=float(summary.get("ctrl_rate_weight", 0.0)),
        nlp=nlp,
        worst_constraint_unit=str(summary.get("worst_constraint_unit", "")),
        started_utc=str(summary.get("started_utc", "")),
    )


def _read_summary(
    run_dir: Path, spath: Path
) -> tuple[dict[str, Any], Problem, SolveOptions, dict[str, Any]]:
    """summary.json, the run's problem (on its own model), options and outcome fields; a
    damaged summary (or model) raises ValueError naming summary.json."""
    try:
        if spath.stat().st_size > MAX_SUMMARY_BYTES:
            raise ValueError(f"larger than {MAX_SUMMARY_BYTES} bytes")
        summary = json.loads(spath.read_text())
        if not isinstance(summary, dict) or not isinstance(summary.get("problem"), dict):
            raise ValueError("not a summary: expected a table with a problem")
        model = _run_model(run_dir, summary)
        pd = dict(summary["problem"])
        od = summary.get("options") or {k: pd[k] for k in _OPTION_KEYS if k in pd}
        if "options" not in summary:  # format 1: options and ctrl_guess inside the problem
            od = dict(od, ctrl_guess=pd.get("ctrl_guess"), ipopt=pd.get("ipopt_options", {}))
        problem = Problem.from_dict(pd, model)
        options = SolveOptions.from_dict(od)
        fields = {k: summary[k] for k in _OUTCOME_KEYS}
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise _damaged(spath, f"not JSON: {exc}") from None
    except RecursionError:
        raise _damaged(spath, "nested too deeply") from None
    except KeyError as exc:
        raise _damaged(spath, f"no field {exc}") from None
    except (TypeError, ValueError) as exc:
        raise _damaged(spath, str(exc)) from None
    return summary, problem, options, fields


def _read_arrays(npath: Path, digest: str | None) -> tuple[Trajectory, dict | None]:
    """solution.npz's trajectory and NLP arrays, checked against summary.json's digest and,
    before anything is loaded, for their dtypes and sizes (a crafted header or a compressed
    bomb is refused, not allocated)."""
    if npath.stat().st_size > MAX_NPZ_BYTES:
        raise _damaged(npath, f"larger than {MAX_NPZ_BYTES} bytes")
    data = npath.read_bytes()
    if digest is not None and hashlib.sha256(data).hexdigest() != digest:
        raise _damaged(npath, "its checksum differs from summary.json's: changed after writing")
    _check_npz_headers(npath, data)
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            missing = [k for k in ARRAYS if k not in z.files]
            if missing:
                raise _damaged(npath, f"arrays {missing} missing")
            tr = Trajectory(
                **{k: z[k] for k in ARRAYS},
                contact_force=z["contact_force"] if "contact_force" in z.files else None,
                **_impact_arrays(z),
            )
            nlp = {k[4:]: z[k] for k in z.files if k.startswith("nlp_")} or None
    except (zipfile.BadZipFile, EOFError, OSError) as exc:
        raise _damaged(npath, f"unreadable: {exc}") from None
    return tr, nlp


MAX_SUMMARY_BYTES = 10_000_000
MAX_NPZ_BYTES = 2_000_000_000
MAX_ARRAY_ELEMENTS = 100_000_000  # far above the largest mesh (4096 partitions, 2 points each)


def _impact_arrays(z) -> dict[str, Any]:
    """The impact arrays of an open solution.npz (None where absent), the point indices as
    ints."""
    out = {k: (z[k] if k in z.files else None) for k in IMPACT_ARRAYS}
    index = out["impact_index"]
    if index is not None:
        out["impact_index"] = np.rint(index).astype(int)
    return out


def _check_npz_headers(npath: Path, data: bytes) -> None:
    """Every member a plain .npy of floats or booleans (no objects, strings or structures),
    stored uncompressed, with a header whose size agrees with the member's."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as z:
            for info in z.infolist():
                if info.compress_type != zipfile.ZIP_STORED:
                    raise _damaged(npath, f"{info.filename} is compressed (np.savez never is)")
                with z.open(info) as f:
                    version = np.lib.format.read_magic(f)
                    if version == (1, 0):
                        shape, _, dtype = np.lib.format.read_array_header_1_0(f)
                    elif version == (2, 0):
                        shape, _, dtype = np.lib.format.read_array_header_2_0(f)
                    else:
                        raise _damaged(npath, f"{info.filename}: .npy format {version}")
                count = int(np.prod(shape, dtype=np.int64)) if shape else 1
                if dtype.kind not in "fb" or dtype.fields is not None:
                    raise _damaged(npath, f"{info.filename} holds {dtype}, not floats or booleans")
                if count > MAX_ARRAY_ELEMENTS or count * dtype.itemsize > info.file_size:
                    raise _damaged(npath, f"{info.filename}'s header claims {count} elements")
    except (zipfile.BadZipFile, EOFError, ValueError, OSError) as exc:
        if isinstance(exc, ValueError) and "damaged" in str(exc):
            raise
        raise _damaged(npath, f"unreadable: {exc}") from None


def _check_arrays(npath: Path, tr: Trajectory, problem: Problem) -> None:
    """Refuse arrays whose shapes do not fit the problem, or that hold NaN or inf."""
    n, nq, nu = tr.t.size, len(problem.initial_qpos), len(problem.ctrl_lower)
    shapes = {
        "qpos": (n, nq),
        "qvel": (n, nq),
        "qacc": (n, nq),
        "ctrl": (n, nu),
        "is_node": (n,),
        "dynamics_enforced": (n,),
    }
    for k, shape in shapes.items():
        if getattr(tr, k).shape != shape:
            raise _damaged(npath, f"{k} has shape {getattr(tr, k).shape}, expected {shape}")
    for k in ("t", "qpos", "qvel", "qacc", "ctrl"):
        if not np.isfinite(getattr(tr, k)).all():
            raise _damaged(npath, f"{k} holds NaN or inf")
