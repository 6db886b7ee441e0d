"""The C kernel of stc_mj.dynamics.inverse (native/inverse.c): the same MuJoCo computations over all
points at once, on several threads.

The C file is compiled on first use with the system C compiler and linked to the mujoco wheel's
own libmujoco, into $STC_MJ_CACHE/native (default ~/.cache/stc_mj/native) under a name keyed
by the source, the mujoco version and the compiler command; compiling to a temporary name and
renaming makes concurrent processes safe; a cached file that does not load (empty, truncated) is
deleted and compiled again, once. ctypes releases the GIL during each call, so the
threads run in parallel. When there is no compiler, compilation fails or STC_MJ_NATIVE=0,
load() returns None and reason() says why; callers then use the Python loops.

Environment: STC_MJ_NATIVE (1 or unset: use the kernel; 0: do not), STC_MJ_THREADS (threads
per kernel, integer >= 1; default min(2, cpu count)), STC_MJ_CACHE (cache root).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import secrets
import shutil
import subprocess
import threading
import weakref
from pathlib import Path

import mujoco
import numpy as np

SOURCE = Path(__file__).with_name("native") / "inverse.c"
FLAGS = ("-O2", "-fPIC", "-shared", "-pthread", "-ffp-contract=off")  # no FMA: as numpy rounds

_lock = threading.Lock()
_loaded: dict[str, object] = {}  # "lib": the CDLL or None, "reason": why None


def threads() -> int:
    """Threads per kernel: STC_MJ_THREADS, else min(2, os.cpu_count())."""
    text = os.environ.get("STC_MJ_THREADS", "").strip()
    if not text:
        return max(1, min(2, os.cpu_count() or 1))
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"STC_MJ_THREADS={text!r}: expected an integer >= 1")
    return n


def enabled() -> bool:
    """False when STC_MJ_NATIVE=0 (read at every call, so it can be changed at run time)."""
    text = os.environ.get("STC_MJ_NATIVE", "").strip()
    if text not in ("", "0", "1"):
        raise ValueError(f"STC_MJ_NATIVE={text!r}: expected 0 (Python loops) or 1 (C kernel)")
    return text != "0"


def cache_dir() -> Path:
    """Where built kernels are kept: $STC_MJ_CACHE/native, default ~/.cache/stc_mj/native."""
    root = os.environ.get("STC_MJ_CACHE")
    base = Path(root) if root else Path.home() / ".cache" / "stc_mj"
    return base / "native"


def _mujoco_library() -> Path | None:
    """The wheel's libmujoco.so.* (the one the Python bindings have loaded)."""
    found = sorted(Path(mujoco.__file__).parent.glob("libmujoco.so*"))
    return found[0] if found else None


def _compile_command(compiler: str, lib: Path, output: str) -> list[str]:
    include = os.path.join(os.path.dirname(mujoco.__file__), "include")
    return [compiler, *FLAGS, "-I", include, str(SOURCE), "-o", output, str(lib)] + [
        f"-Wl,-rpath,{lib.parent}"
    ]


def _target(compiler: str, lib: Path, source: bytes) -> Path:
    """The cache file for this source, mujoco version and compiler command."""
    key = hashlib.sha256(source)
    key.update(mujoco.__version__.encode())
    key.update("\0".join(_compile_command(compiler, lib, "OUT")).encode())
    return cache_dir() / f"inverse-{key.hexdigest()[:16]}.so"


def cached_kernel() -> Path | None:
    """The file the kernel is (or would be) cached in; None without a compiler, libmujoco or
    the source."""
    compiler = shutil.which("cc") or shutil.which("gcc")
    lib = _mujoco_library()
    if compiler is None or lib is None or not SOURCE.is_file():
        return None
    return _target(compiler, lib, SOURCE.read_bytes())


def _compile(compiler: str, lib: Path, target: Path) -> str:
    """Compile into target (through a temporary name and a rename); "" or why not."""
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return f"cache folder {target.parent} not writable: {exc.strerror}"
    # Unique per process and attempt; the linker creates it with the umask's permissions.
    tmp = str(target.with_name(f"{target.stem}.{os.getpid()}.{secrets.token_hex(4)}.tmp"))
    try:
        run = subprocess.run(
            _compile_command(compiler, lib, tmp), capture_output=True, text=True, timeout=120
        )
        if run.returncode != 0:
            first = (run.stderr.strip().splitlines() or ["no message"])[0]
            return f"compilation failed: {first[:200]}"
        os.replace(tmp, target)
    except (OSError, subprocess.SubprocessError) as exc:
        return f"compilation failed: {exc}"
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return ""


def _open(target: Path) -> tuple[ctypes.CDLL | None, str]:
    try:
        cdll = ctypes.CDLL(str(target))
        _declare(cdll)
    except (OSError, AttributeError) as exc:  # not a library, or not this kernel's
        return None, f"cannot load {target.name}: {exc}"
    return cdll, ""


def _build() -> tuple[ctypes.CDLL | None, str]:
    """(library, "") or (None, reason).

    A cached file that does not load (empty or truncated by a full disk or a killed
    compiler, say) is deleted and compiled again, once: otherwise every process after it
    would fall back to the Python loops, at half the speed, for good.
    """
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        return None, "no C compiler (cc or gcc) on PATH"
    lib = _mujoco_library()
    if lib is None:
        return None, "libmujoco.so not found in the mujoco package"
    try:
        source = SOURCE.read_bytes()
    except OSError as exc:
        return None, f"cannot read {SOURCE.name}: {exc.strerror}"
    target = _target(compiler, lib, source)
    if target.exists():
        cdll, why = _open(target)
        if cdll is not None:
            return cdll, ""
        try:
            target.unlink()
        except FileNotFoundError:
            pass  # another process is rebuilding it too
        except OSError as exc:
            return None, f"{why}; cannot delete it: {exc.strerror}"
    why = _compile(compiler, lib, target)
    if why:
        return None, why
    return _open(target)


def _declare(lib: ctypes.CDLL) -> None:
    p, i, d = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
    lib.stc_create.restype = p
    lib.stc_create.argtypes = [p, i]
    lib.stc_destroy.restype = None
    lib.stc_destroy.argtypes = [p]
    lib.stc_residuals.argtypes = [p, p, i, p]
    lib.stc_jacobian_blocks.argtypes = [p, p, i, d, p]
    lib.stc_hessian_blocks.argtypes = [p, p, i, p, i, d, d, i, i, p]


def load() -> ctypes.CDLL | None:
    """The compiled kernel, or None (see reason()). Compiles at most once per process."""
    if not enabled():
        return None
    with _lock:
        if "lib" not in _loaded:
            _loaded["lib"], _loaded["reason"] = _build()
        return _loaded["lib"]  # type: ignore[return-value]


def reason() -> str:
    """Why load() returns None ("" when it does not)."""
    if not enabled():
        return "STC_MJ_NATIVE=0"
    load()
    return str(_loaded.get("reason", ""))


def unsupported(m: mujoco.MjModel) -> str:
    """Why the kernel cannot take model m ("" if it can): what the C code or MuJoCo's
    mjd_inverseFD would refuse there raises no Python error but aborts the process."""
    if m.nq != m.nv:
        return "nq != nv (ball or free joints)"
    if m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
        return "RK4 integrator (not a derivative model)"
    if m.opt.noslip_iterations:
        return "noslip solver"
    if m.opt.enableflags & int(mujoco.mjtEnableBit.mjENBL_SLEEP):
        return "sleeping enabled"
    return ""


class Kernel:
    """The C kernel bound to one MuJoCo model, with `threads` worker mjData.

    Same inputs and outputs as residual.residuals, residual_jacobian_blocks and
    residual_hessian_blocks (z: (nz, npts) = [q; v; a; ctrl] per column). One call at a time
    per kernel (a lock): the calls release the GIL and the workers' mjData are shared.
    """

    def __init__(self, lib: ctypes.CDLL, m: mujoco.MjModel, threads: int):
        self._lib = lib
        self.m = m  # the C handle points into m: keep it alive
        self.nq, self.nv, self.nu = m.nq, m.nv, m.nu
        self.nz = m.nq + 2 * m.nv + m.nu
        handle = lib.stc_create(m._address, threads)
        if not handle:
            raise MemoryError("stc_create: cannot allocate the worker mjData")
        self._handle = handle
        self.threads = threads
        self._busy = threading.Lock()
        self._finalizer = weakref.finalize(self, lib.stc_destroy, handle)

    def close(self) -> None:
        """Free the worker mjData now (otherwise when the kernel is collected)."""
        with self._busy:
            self._finalizer()

    def _points(self, z: np.ndarray) -> np.ndarray:
        """z (nz, npts) as npts consecutive z_p vectors (its Fortran order)."""
        if not self._finalizer.alive:
            raise RuntimeError("the kernel is closed")
        z = np.asfortranarray(z, dtype=np.float64)
        if z.ndim != 2 or z.shape[0] != self.nz:
            raise ValueError(f"z must be ({self.nz}, npts), got {z.shape}")
        return z

    def residuals(self, z: np.ndarray) -> np.ndarray:
        """r (nv, npts) in N or N.m."""
        z = self._points(z)
        r = np.empty((z.shape[1], self.nv))
        with self._busy:
            self._lib.stc_residuals(self._handle, z.ctypes.data, z.shape[1], r.ctypes.data)
        return r.T

    def jacobian_blocks(self, z: np.ndarray, eps: float) -> np.ndarray:
        """(npts, nz, nv): block p = d r_p / d z_p transposed; mjd_inverseFD step eps."""
        z = self._points(z)
        out = np.empty((z.shape[1], self.nz, self.nv))
        with self._busy:
            self._lib.stc_jacobian_blocks(
                self._handle, z.ctypes.data, z.shape[1], eps, out.ctypes.data
            )
        return out

    def hessian_blocks(
        self,
        z: np.ndarray,
        vary: np.ndarray,
        eps: float,
        step: float,
        skip_dfda_v: bool = False,
        mixed_from_q: bool = True,
    ) -> np.ndarray:
        """(npts, nz, nv, nz): D[p, i, j, k] = d^2 r_j / dz_i dz_k, central differences of
        step * max(1, |z_k|) over k in vary, as residual.residual_hessian_blocks.

        skip_dfda_v: the velocity probes leave d/da out, so d^2 r / da dv is exactly zero
        instead of the reference's rounding noise there (~1e-6 of the largest entry). Right only
        where d r / da does not depend on v: true of M(q) a, not of discrete-time inverse
        dynamics (invdiscrete) with an implicit integrator and velocity-dependent damping.
        Measured on the lamp: Hessian blocks 6% faster, the solve ~2%; so off by default.

        mixed_from_q: as residual.residual_hessian_blocks (velocity probes difference the v and
        ctrl rows only; d2r/dq dv from the q probes by symmetry).
        """
        z = self._points(z)
        vary = np.ascontiguousarray(vary, dtype=np.intc)
        out = np.empty((z.shape[1], self.nz, self.nv, self.nz))
        with self._busy:
            code = self._lib.stc_hessian_blocks(
                self._handle,
                z.ctypes.data,
                z.shape[1],
                vary.ctypes.data,
                vary.size,
                eps,
                step,
                int(skip_dfda_v),
                int(mixed_from_q),
                out.ctypes.data,
            )
        if code != 0:
            raise ValueError(f"vary must hold distinct indices in [0, {self.nq + self.nv})")
        return out


def kernel(m: mujoco.MjModel, n_threads: int | None = None) -> tuple[Kernel | None, str]:
    """(Kernel for m, "native, N threads") or (None, "python: <reason>")."""
    n = threads() if n_threads is None else int(n_threads)
    if n < 1:
        raise ValueError(f"threads must be >= 1, got {n}")
    lib = load()
    if lib is None:
        return None, f"python: {reason()}"
    why = unsupported(m)
    if why:
        return None, f"python: {why}"
    return Kernel(lib, m, n), f"native, {n} thread{'s' if n > 1 else ''}"
