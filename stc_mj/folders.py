"""Output folders that never lose a result: what a folder is, one writer at a time, an atomic
swap of old for new, recovery after a kill, and a manifest of checksums.

- **What may be replaced**: only a folder this tool wrote (a run: `manifest.json` of kind
  "run", or a run of format 1; a sweep: `manifest.json` of kind "sweep" or results.csv with
  run folders; a check's output: `manifest.json` of kind "check") or an empty one. Anything
  else is refused, naming what is there.
- **One writer per folder**: `output_lock` holds an exclusive `flock` on a hidden sibling
  `.NAME.lock` for the whole solve/validate/sweep; a second writer is refused at once. The
  kernel drops the lock when its holder dies, even by kill -9.
- **Atomic swap**: a result is written into a hidden sibling and exchanged with the old folder
  by one `renameat2(RENAME_EXCHANGE)` where Linux offers it (two renames elsewhere, recovered at
  the next start), with SIGINT and SIGTERM held off for the few system calls of the swap.
- **Recovery**: the hidden temporaries of NAME (`.NAME.tmp-*`, `.NAME.old-*`) left by a killed
  writer are removed, or the old folder restored if only it survived, when the next writer
  takes the lock.
- **Manifest**: `manifest.json` lists the SHA-256 of every file of a run folder; a reader
  refuses a folder whose files do not match it, or that has none. A sweep writes its own
  (`write_sweep_manifest`) when it starts ("complete": false) and when it ends.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import hashlib
import json
import os
import shutil
import signal
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

MANIFEST = "manifest.json"
RUN, SWEEP, CHECK = "run", "sweep", "check"  # CHECK: `stc-mj check --out`, run folders inside
_TEMP_MARKS = (".tmp-", ".old-")
_RENAME_EXCHANGE = 2  # linux/fs.h
_SWEEP_FILES = {"results.csv", "report.md", "figures", MANIFEST}


class OutputError(PermissionError):
    """An output folder that is refused or cannot be written (the CLI's exit 5)."""


class OutputBusy(OutputError, FileExistsError):
    """Another writer holds the folder's lock."""


class OutputExists(OutputError, FileExistsError):
    """The folder holds a result and overwriting was not asked for."""


# -- what a folder is ---------------------------------------------------------------------
def read_manifest(folder: Path) -> dict[str, Any] | None:
    """The folder's manifest, or None when it has none (or it is not a manifest of ours)."""
    path = folder / MANIFEST
    if not path.is_file() or path.stat().st_size > 1_000_000:
        return None
    try:
        data = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError, RecursionError):
        return None
    if not isinstance(data, dict) or data.get("tool") != "stc_mj":
        return None
    return data


def folder_kind(folder: Path) -> str | None:
    """RUN, SWEEP, "empty", or None for a folder this tool did not write."""
    if not folder.is_dir():
        return None
    entries = [p for p in folder.iterdir() if not p.name.startswith(".")]
    hidden = [p for p in folder.iterdir() if p.name.startswith(".")]
    if not entries and all(_is_temporary(p.name) for p in hidden):
        return "empty"
    manifest = read_manifest(folder)
    if manifest is not None and manifest.get("kind") in (RUN, SWEEP, CHECK):
        return str(manifest["kind"])
    names = {p.name for p in entries}
    if {"summary.json", "solution.npz"} <= names and _legacy_run(folder):
        return RUN
    if "results.csv" in names and all(
        p.name in _SWEEP_FILES or (p.is_dir() and folder_kind(p) == RUN) for p in entries
    ):
        return SWEEP
    return None


def _legacy_run(folder: Path) -> bool:
    try:
        summary = json.loads((folder / "summary.json").read_text())
    except (ValueError, UnicodeDecodeError, RecursionError, OSError):
        return False
    return isinstance(summary, dict) and "format_version" in summary and "problem" in summary


def _is_temporary(name: str) -> bool:
    return name.startswith(".") and any(mark in name for mark in _TEMP_MARKS + (".lock",))


def describe(folder: Path, limit: int = 4) -> str:
    """'notes.txt, src/ and 3 more': what a folder holds, for a refusal."""
    entries = sorted(folder.iterdir(), key=lambda p: p.name)
    shown = [p.name + ("/" if p.is_dir() else "") for p in entries[:limit]]
    more = len(entries) - limit
    return ", ".join(shown) + (f" and {more} more" if more > 0 else "")


def check_output(target: Path, *, overwrite: bool, kind: str = RUN) -> None:
    """Refuse, before any work, an output that must not be written: a path that is not a
    folder or is a symbolic link, a folder holding a result (without overwrite), a folder this
    tool did not write (always), or one that cannot be written. Creates nothing."""
    target = Path(target)
    if target.is_symlink():
        raise OutputError(f"output path {target} is a symbolic link; give a real folder")
    if target.exists() and not target.is_dir():
        raise OutputError(f"output path {target} exists and is not a folder")
    if len(target.name.encode()) > 255:
        raise OutputError(f"output folder name {target.name[:40]}... is longer than 255 bytes")
    if target.is_dir():
        found = folder_kind(target)
        if found is None:
            raise OutputError(
                f"output folder {target} holds files that are not a {kind} of stc_mj "
                f"({describe(target)}); it is never replaced: choose another folder"
            )
        if found not in ("empty", kind):
            raise OutputError(f"output folder {target} holds a {found}, not a {kind}")
        if found != "empty" and not overwrite:
            raise OutputExists(
                f"output folder {target} already holds a {kind}; pass --overwrite to replace it"
            )
    ancestor = next((a for a in target.parents if a.exists() or a.is_symlink()), Path("."))
    if not ancestor.is_dir():
        raise OutputError(f"output folder {target} cannot be written: {ancestor} is not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputError(f"output folder {target} cannot be written: {ancestor} is read-only")


# -- one writer at a time -----------------------------------------------------------------
def sibling(target: Path, mark: str) -> str:
    """The name of a hidden sibling of target: '.NAME<mark>', or for a name near the 255-byte
    limit '.stc_mj-<hash><mark>' (so that any legal name works)."""
    if len(target.name.encode()) <= 200:
        return f".{target.name}{mark}"
    return f".stc_mj-{hashlib.sha256(target.name.encode()).hexdigest()[:16]}{mark}"


def lock_path(target: Path) -> Path:
    """The hidden lock file beside the folder."""
    return target.with_name(sibling(target, ".lock"))


@contextlib.contextmanager
def output_lock(target: Path) -> Iterator[None]:
    """Hold the folder's exclusive lock (creating parent folders only now); on entry the
    leftovers of a killed writer are cleaned up. Raises OutputBusy if another process holds it."""
    target = Path(target).absolute()
    created = [a for a in target.parents if not a.exists()]
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"output folder {target} cannot be written: {exc.strerror}") from None
    path = lock_path(target)
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise OutputBusy(
                f"output folder {target} is being written by another stc-mj process; "
                "wait for it or choose another folder"
            ) from None
        try:  # the file we locked may have been unlinked by its last holder: retry
            if os.stat(path).st_ino == os.fstat(fd).st_ino:
                break
        except FileNotFoundError:
            pass
        os.close(fd)
    try:
        recover(target)
        yield
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
        os.close(fd)
        if not target.exists():  # nothing written: remove the parent folders made for it
            for folder in created:  # deepest first
                with contextlib.suppress(OSError):
                    folder.rmdir()


def recover(target: Path) -> list[str]:
    """Undo what a killed writer of target left (call with the lock held): restore an old
    folder that was moved aside when no result is in place, then remove the temporaries."""
    done = []
    olds = sorted(target.parent.glob(glob_escape(sibling(target, ".old-")) + "*"))
    if not target.exists() and olds:
        olds[-1].rename(target)
        done.append(f"restored {target} from {olds[-1].name}")
        olds = olds[:-1]
    for p in [*olds, *target.parent.glob(glob_escape(sibling(target, ".tmp-")) + "*")]:
        shutil.rmtree(p, ignore_errors=True)
        done.append(f"removed {p.name}")
    return done


def glob_escape(name: str) -> str:
    """name with glob metacharacters escaped."""
    return "".join(f"[{c}]" if c in "*?[]" else c for c in name)


def temporary_sibling(target: Path) -> Path:
    """A new hidden folder beside target for a result in progress (permissions as mkdir's)."""
    tmp = Path(tempfile.mkdtemp(prefix=sibling(target, ".tmp-"), dir=target.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)
    return tmp


# -- the swap -----------------------------------------------------------------------------
@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM wait until the block ends; the first that came is then handed to the
    handler it would have met (a Python handler is called, a default action re-sent).

    The Python handlers are swapped for one that notes the signal: Python runs its handlers in
    the main thread whichever thread the system delivered to, while a thread's signal mask
    would not hold a signal the system hands to another thread (numpy's and MuJoCo's). Off the
    main thread nothing can be held and the block runs as it is."""
    hits: list[tuple[signal.Signals, Any]] = []

    def note(signum: int, frame: Any) -> None:
        hits.append((signal.Signals(signum), frame))

    try:
        previous = {sig: signal.signal(sig, note) for sig in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if hits:
            signum, frame = hits[0]
            handler = previous[signum]
            if callable(handler):
                handler(signum, frame)
            elif handler != signal.SIG_IGN:
                os.kill(os.getpid(), signum)


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two paths (Linux renameat2); False where the system cannot."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd = -100
    rc = renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), _RENAME_EXCHANGE)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def install(new: Path, target: Path) -> None:
    """Put the complete folder `new` at `target`, replacing an old one: one atomic exchange
    where possible; signals held off so that the path is never left without a result."""
    with signals_held():
        if not target.exists():
            new.rename(target)
            return
        if _exchange(new, target):
            old = new  # after the exchange the old result sits at the temporary name
        else:
            old = target.with_name(sibling(target, f".old-{os.getpid()}"))
            target.rename(old)
            new.rename(target)
        shutil.rmtree(old, ignore_errors=True)


# -- manifest -----------------------------------------------------------------------------
def _digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def write_manifest(folder: Path, kind: str = RUN) -> None:
    """Record the SHA-256 of every file in folder (subfolders for a sweep's figures only)."""
    files = {
        str(p.relative_to(folder)): _digest(p)
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name != MANIFEST and not p.name.startswith(".")
        and (kind == RUN or p.parent == folder)
    }  # fmt: skip
    data = {"tool": "stc_mj", "kind": kind, "files": files}
    (folder / MANIFEST).write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")


def write_sweep_manifest(folder: Path, *, complete: bool, **info: Any) -> None:
    """A sweep folder's manifest.json, written atomically (a kill leaves the old one or the
    new): kind SWEEP, `complete`, info (e.g. the settings and task list) and, when complete,
    the SHA-256 of its own files (results.csv, report.md, figures/*; not the run folders, which
    have their own manifests). Written when a sweep starts, so that even a killed sweep's folder
    is recognisable, and again when it ends."""
    files = {}
    if complete:
        for p in sorted([*folder.glob("*"), *folder.glob("figures/**/*")]):
            rel = p.relative_to(folder)
            if p.is_file() and p.name != MANIFEST and not any(s.startswith(".") for s in rel.parts):
                files[str(rel)] = _digest(p)
    data = {"tool": "stc_mj", "kind": SWEEP, "complete": complete, **info, "files": files}
    fd, tmp = tempfile.mkstemp(prefix=f".{MANIFEST}.tmp-", dir=folder)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(json.dumps(data, indent=1, sort_keys=True) + "\n")
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, folder / MANIFEST)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def verify_manifest(folder: Path) -> None:
    """Refuse a run folder whose files differ from its manifest, lack one, or has none; a
    ValueError naming the file."""
    manifest = read_manifest(folder)
    if manifest is None or manifest.get("kind") != RUN:
        raise ValueError(f"{folder} is not a complete run folder: {MANIFEST} missing or damaged")
    files = manifest.get("files")
    if not isinstance(files, dict) or "solution.npz" not in files or "summary.json" not in files:
        raise ValueError(f"{folder / MANIFEST} is damaged (no file list)")
    for name, digest in files.items():
        path = folder / str(name)
        if not path.is_file():
            raise ValueError(f"{folder} is not a complete run folder: {name} missing")
        if _digest(path) != digest:
            raise ValueError(
                f"{path} is damaged or not a run file (its checksum differs from {MANIFEST}'s: "
                "changed after writing)"
            )


def is_incomplete(folder: Path) -> bool:
    """A writer's temporary (a result in progress or an old one moved aside)."""
    return _is_temporary(folder.name)
