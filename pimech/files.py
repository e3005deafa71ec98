"""Files: atomic writes that honour the umask, bounded reads of regular files
only, and the clean-up of this module's own temporary files."""

from __future__ import annotations

import os
import stat
import tempfile
import threading
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from .errors import GeometryError

#: Every temporary file of :func:`write_atomic` is ``.<name>.<random>`` + this,
#: so a clean-up removes only what pimech itself left behind.
TEMPORARY_SUFFIX = ".pimech.tmp"

_umask_lock = threading.Lock()


def _umask() -> int:
    """The process's umask (Linux reports it; elsewhere it is read by setting it back)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    with _umask_lock:
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


def write_atomic(path: Path, data: bytes | bytearray, mode: int | None = None) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and
    a rename, so a reader (or a resumed run) never sees a half-written file.

    The file gets ``mode``, or else the mode a plain ``open`` would give it
    (0666 less the umask), not the temporary file's 0600.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=TEMPORARY_SUFFIX, dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            os.fchmod(fh.fileno(), 0o666 & ~_umask() if mode is None else mode)
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def remove_temporaries(folder: Path, names: Iterable[str]) -> None:
    """Remove what killed atomic writes of ``folder/<name>`` left behind (this
    folder only, these names only)."""
    for name in names:
        for tmp in folder.glob(f".{name}.*{TEMPORARY_SUFFIX}"):
            if tmp.is_file() and not tmp.is_symlink():
                tmp.unlink(missing_ok=True)


def _kind(mode: int) -> str:
    return ("a folder" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode)
            else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "a socket")


def _read_at_most(fh: Any, limit: int, expected: int) -> bytes:
    """At most ``limit`` bytes. A read of n bytes allocates n at once, so the first read
    asks for the size the file claims, and a file that grows is read on in chunks."""
    first = fh.read(min(limit, expected + 1))
    if len(first) <= expected or len(first) >= limit:
        return bytes(first)
    chunks = [first]
    total = len(first)
    while total < limit:
        chunk = fh.read(min(limit - total, 1 << 24))
        if not chunk:
            break
        chunks.append(chunk)
        total += len(chunk)
    return b"".join(chunks)


def _open_regular(path: str | os.PathLike[str], where: str, error: Any) -> tuple[int, os.stat_result]:
    """A descriptor on ``path`` and its status, refused unless it is a regular file.

    Opened without blocking and checked on the descriptor, so a FIFO never
    hangs the caller and nothing can be swapped in between.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise error(where, f"cannot read file ({exc.strerror or exc})") from None
    info = os.fstat(fd)
    if not stat.S_ISREG(info.st_mode):
        os.close(fd)
        raise error(where, f"is {_kind(info.st_mode)}, not a regular file")
    return fd, info


def require_regular(path: str | os.PathLike[str], where: str | None = None,
                    error: type[GeometryError] | Any = GeometryError) -> int:
    """The size of ``path``, a regular file (checked without blocking on a FIFO), for readers
    that open it themselves (memory maps, Parquet)."""
    fd, info = _open_regular(path, where or str(path), error)
    os.close(fd)
    return int(info.st_size)


def read_regular(path: str | os.PathLike[str], limit: int, where: str | None = None,
                 error: type[GeometryError] | Any = GeometryError) -> bytes:
    """The bytes of a *regular* file of at most ``limit`` bytes.

    FIFOs, devices and directories (also behind a symbolic link, e.g. a
    ``model.ply`` pointing at ``/dev/zero``) are refused before reading
    (:func:`_open_regular`). The read stops at ``limit + 1`` bytes whatever
    the size claimed.
    """
    where = where or str(path)
    fd, info = _open_regular(path, where, error)
    if info.st_size > limit:
        os.close(fd)
        raise error(where, f"file of {info.st_size} bytes exceeds the limit of {limit} bytes")
    with os.fdopen(fd, "rb") as fh:
        try:
            data = _read_at_most(fh, limit + 1, info.st_size)
        except OSError as exc:
            raise error(where, f"cannot read file ({exc.strerror or exc})") from None
    if len(data) > limit:
        raise error(where, f"file exceeds the limit of {limit} bytes")
    return data
