"""Every command's output, written whole or not at all.

A command writes into a staging folder beside its target (`.NAME.partial-PID`). When everything is
written, the manifest `run.json` goes in last (the command, its arguments, the version, the inputs'
and the written files' SHA-256, `complete: true`), and the staging folder takes the target's place
in one rename: Linux's renameat2(RENAME_EXCHANGE) swaps the two folders atomically, so a reader
sees the whole old run or the whole new one, never a mixture; where the exchange is not supported
two renames leave a moment with no folder, still never a mixture. Files of an earlier run never
survive beside a new one (the old folder is removed whole), and a failed, interrupted or killed run
leaves the previous one as it was. A staging folder left by a killed run is removed by the next run
into the same target.

A target is replaced only when it is empty or holds a `run.json` (a folder some gaitsim run wrote):
`--out ~/Documents` must never delete a user's files.

Single-file outputs (settings and trajectory files, MJCF) are written to a temporary file beside
the target and renamed over it (`write_file_atomically`); they say in a comment which command wrote
them, so they carry no manifest.
"""
from __future__ import annotations

import ctypes
import errno
import hashlib
import json
import os
import shutil
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

MANIFEST = "run.json"
# Write errors that say the disk, not the command, failed (a bare write() names no file).
_DISK_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EIO, errno.EROFS}

_invocation: dict = {}


class OutputError(ValueError):
    """An output cannot be written (or must not be replaced); the previous one is intact."""


@contextmanager
def invocation(argv, args):
    """While a command runs, the command line and parsed arguments that run.json records (the CLI
    wraps each command in it; outside it, run.json names the API job instead)."""
    _invocation.update(command="gaitsim " + " ".join(argv),
                       arguments={k: v for k, v in sorted(vars(args).items()) if k != "func"})
    try:
        yield
    finally:
        _invocation.clear()


def check_target(target: str | Path) -> Path:
    """The output folder `target`, refused (OutputError) when a run may not replace it: a file, or a
    folder holding files that no gaitsim run wrote. Cheap: call it before long work, so that a
    search of an hour does not end on a bad --out."""
    if str(target) == "":
        raise OutputError("the output folder is an empty path; give --out a folder")
    target = Path(target)
    if target.exists() and not target.is_dir():
        raise OutputError(f"{target}: is a file, not a folder; give --out a folder")
    if target.is_dir() and any(target.iterdir()) and not (target / MANIFEST).is_file():
        raise OutputError(f"{target}: holds files that no gaitsim run wrote (no {MANIFEST}); a run replaces its "
                          "output folder whole, so choose a new or empty folder")
    for parent in target.resolve().parents:
        if (parent / MANIFEST).is_file():  # the next run into that folder would delete this one
            raise OutputError(f"{target}: is inside {parent}, the output of another run ({parent / MANIFEST}); "
                              "that run's next rerun would delete it, so write beside it instead")
    _check_parent(target)
    return target


@contextmanager
def output_folder(target: str | Path, inputs=(), job: str = "", extra: dict | None = None):
    """Yield a staging folder; on a clean exit write run.json into it and swap it into `target`.

    `inputs`: the files (or folders of files) the run read, hashed into the manifest. `job` names
    the run when it was not started from the command line (the API); `extra` is added to run.json."""
    target = check_target(target)
    for f in map(Path, inputs):
        if f.resolve() == target.resolve() or target.resolve() in f.resolve().parents:
            raise OutputError(f"{target}: holds the input {f}; the run replaces its output folder whole, so write "
                              "the output elsewhere")
    started = time.time()
    _remove_abandoned_staging(target)
    staging = target.parent / f".{target.name}.partial-{os.getpid()}"
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        if staging.exists():  # this process's own leftover (an earlier failure in the same session)
            shutil.rmtree(staging)
        staging.mkdir()
    except OSError as exc:
        raise OutputError(f"{target}: cannot create the output folder: {exc.strerror}") from None
    try:
        yield staging
        _write_manifest(staging, inputs, job, started, extra or {})
        _swap_into_place(staging, target)
    except OSError as exc:
        shutil.rmtree(staging, ignore_errors=True)
        if _is_write_failure(exc, staging):
            raise OutputError(f"{target}: cannot write the output ({exc.strerror}); the previous run there is "
                              "intact") from None
        raise
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def in_target(path: str | Path, staging: Path, target: str | Path) -> Path:
    """Where a file written into `staging` is once the run is in place (for messages and reports)."""
    return Path(target) / Path(path).relative_to(staging)


def write_file_atomically(path: str | Path, text: str) -> Path:
    """`text` into `path` through a temporary file beside it: the old file or the new, never half."""
    path = check_file_target(path)
    tmp = path.parent / f".{path.name}.partial-{os.getpid()}"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise OutputError(f"{path}: cannot write: {exc.strerror}; the previous file (if any) is intact") from None
    return path


def check_file_target(path: str | Path) -> Path:
    """A single-file output refused before the work when it cannot be written there."""
    if str(path) == "":
        raise OutputError("the output file is an empty path; give --out a file name")
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{path}: is a folder; give a file name")
    if path.exists() and not path.is_file():  # a FIFO or a device: a rename would replace it with a file
        raise OutputError(f"{path}: is not a regular file (a device or a pipe); give a file name")
    _check_parent(path)
    return path


def _check_parent(path: Path) -> None:
    """The nearest existing folder above `path` must be a folder we may write into."""
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise OutputError(f"{path}: {parent} is a file, not a folder")
            try:  # a real write, not os.access: root passes every access check, /proc and /sys refuse files
                os.rmdir(tempfile.mkdtemp(prefix=".gaitsim-probe-", dir=parent))
            except OSError as exc:
                raise OutputError(f"{path}: cannot write into {parent} ({exc.strerror})") from None
            return


def _is_write_failure(exc: OSError, staging: Path) -> bool:
    name = getattr(exc, "filename", None)
    if name is not None:
        return str(Path(name).resolve()).startswith(str(staging.resolve()))
    return exc.errno in _DISK_ERRNOS


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _files_of(paths) -> list[Path]:
    found = []
    for p in map(Path, paths):
        if p.is_dir():
            found += sorted(f for f in p.rglob("*") if f.is_file())
        elif p.is_file():
            found.append(p)
    return found


def _write_manifest(staging: Path, inputs, job: str, started: float, extra: dict) -> None:
    from .. import __version__

    written = sorted(f for f in staging.rglob("*") if f.is_file())
    manifest = {
        "command": _invocation.get("command") or f"python API: {job or 'gaitsim'}",
        "arguments": _invocation.get("arguments", {}),
        "gaitsim_version": __version__,
        "python": sys.version.split()[0],
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(started)),
        "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "inputs": {str(f): {"bytes": f.stat().st_size, "sha256": _sha256(f)} for f in _files_of(inputs)},
        "files": {str(f.relative_to(staging)): {"bytes": f.stat().st_size, "sha256": _sha256(f)} for f in written},
        **extra,
        "complete": True,
    }
    with open(staging / MANIFEST, "w", encoding="utf-8") as f:
        f.write(json.dumps(manifest, indent=2, default=str) + "\n")
        f.flush()
        os.fsync(f.fileno())


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux renameat2 RENAME_EXCHANGE); False where not supported."""
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    return renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0


def _swap_into_place(staging: Path, target: Path) -> None:
    if not target.exists():
        try:
            os.rename(staging, target)
            return
        except OSError as exc:
            # another run put its folder there since the check (two runs into one folder, finishing
            # together): swap with it as with any earlier run
            if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
                raise
    if _exchange(staging, target):  # staging now holds the old run
        shutil.rmtree(staging, ignore_errors=True)
        return
    old = target.parent / f".{target.name}.old-{os.getpid()}"
    os.rename(target, old)
    os.rename(staging, target)
    shutil.rmtree(old, ignore_errors=True)


def _remove_abandoned_staging(target: Path) -> None:
    """Staging folders of runs that were killed (their process is gone) never pile up."""
    if not target.parent.is_dir():
        return
    for leftover in [*target.parent.glob(f".{target.name}.partial-*"), *target.parent.glob(f".{target.name}.old-*")]:
        pid = leftover.name.rsplit("-", 1)[-1]
        if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
            shutil.rmtree(leftover, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
