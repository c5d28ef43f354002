"""Result folders: one writer at a time, files written whole or not at all, checked up front.

* :func:`locked` holds an exclusive lock on a folder (``flock`` of ``DIR/.rptc-pin.lock``) for
  the time of a run or sweep: a second process that wants to write there gets a one-line
  :class:`~rptc_pin.errors.ResultError` at once instead of mixing its files with the first
  one's. The lock is released by the kernel when the process ends, however it ends; the lock
  file itself stays (an empty file; deleting it would let two processes lock two inodes).
  Within one process the lock is re-entrant (``run`` locks, then its report and HTML export).
  On a file system without locks (some NFS mounts) the folder is used unlocked.
* :func:`atomic_write` writes a file through a temporary sibling and ``os.replace``: readers
  see the old file or the new one, never half of one, and a failure (full disk, Ctrl-C) leaves
  no temporary file behind.
* :func:`check_writable` fails before any work when a folder cannot be created or written.
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from ..errors import FolderInUseError, ResultError
from ..util.jsonutil import dumps

__all__ = ["LOCK_FILE", "atomic_write", "check_writable", "is_empty", "locked", "write_json"]

LOCK_FILE = ".rptc-pin.lock"

_NO_LOCKS = (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL)
_HELD: dict[str, list] = {}  # resolved folder -> [open lock file, depth]


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def is_empty(path: Path) -> bool:
    """Whether a folder holds nothing but the lock file (a missing folder is empty)."""
    path = Path(path)
    return not path.exists() or all(p.name == LOCK_FILE for p in path.iterdir())


def check_writable(path: str | Path) -> Path:
    """Create folder ``path`` (and its parents) and check that files can be written in it.

    Raises:
        ResultError: ``path`` is a file, or cannot be created or written (read-only, full).
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ResultError(f"--out '{path}' is a file, not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".rptc-pin-probe-", dir=path)
        try:
            os.write(fd, b"x")
        finally:
            os.close(fd)
            os.unlink(probe)
    except OSError as exc:
        raise ResultError(f"cannot write into '{path}': {_one_line(exc)}") from None
    return path


@contextlib.contextmanager
def locked(path: str | Path) -> Iterator[Path]:
    """Hold the exclusive lock of folder ``path`` (created if missing) inside the ``with``.

    Raises:
        ResultError: another process holds it, or the folder cannot be written.
    """
    import fcntl

    path = check_writable(path)
    key = str(path.resolve())
    held = _HELD.get(key)
    if held is not None:
        held[1] += 1
        try:
            yield path
        finally:
            held[1] -= 1
        return
    try:
        fh = open(path / LOCK_FILE, "a+", encoding="utf-8")  # noqa: SIM115 - held across the yield
    except OSError as exc:
        raise ResultError(f"cannot write into '{path}': {_one_line(exc)}") from None
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno not in _NO_LOCKS:  # a file system without locks (some NFS): go on unlocked
            fh.close()
            if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise FolderInUseError(
                    f"'{path}' is in use by another rptc-pin process; wait for it to finish or choose another --out"
                ) from None
            raise ResultError(f"cannot lock '{path}': {_one_line(exc)}") from None
    _HELD[key] = [fh, 1]
    try:
        yield path
    finally:
        del _HELD[key]
        fh.close()  # releases the lock


@contextlib.contextmanager
def atomic_write(path: str | Path, mode: str = "w") -> Iterator[IO]:
    """Open a temporary sibling of ``path`` for writing; on success it replaces ``path``.

    ``mode`` is ``"w"`` (text, UTF-8) or ``"wb"``. On any exception the temporary file is
    removed and the old ``path`` (if any) is left as it was.

    Raises:
        ResultError: the file cannot be written (the original OSError's message in one line).
    """
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise ResultError(f"cannot write '{path}': {_one_line(exc)}") from None
    ok = False
    try:
        with os.fdopen(fd, mode, **({} if "b" in mode else {"encoding": "utf-8"})) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644 & ~_umask())
        os.replace(tmp, path)
        ok = True
    except OSError as exc:
        raise ResultError(f"cannot write '{path}': {_one_line(exc)}") from None
    finally:
        if not ok:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_json(path: str | Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON, atomically (see :func:`atomic_write`)."""
    with atomic_write(path) as fh:
        fh.write(dumps(obj, indent=2) + "\n")
