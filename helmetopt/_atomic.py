"""Atomic file writes: a reader (or a crash) sees the old file or the new one, never a
half-written one.

Each write goes to a hidden temporary file in the destination's folder (so that the
final rename stays on one file system), is flushed to disk, and is renamed onto the
destination; on any failure, Ctrl-C included, the temporary file is removed and the
destination is left as it was.
"""

import contextlib
import errno
import os
import re
import secrets
import stat
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path to write ``path``'s new content into, by name (``savefig``,
    ``np.savez``); it keeps ``path``'s suffix, so that writers that infer a format
    from the name (or append one) see the right one. Renamed onto ``path`` on leaving
    the block without an exception."""
    path = Path(path)
    _require_regular_or_absent(path)
    temporary = path.with_name(f".{path.stem}.{secrets.token_hex(4)}.tmp{path.suffix}")
    try:
        yield temporary
        _fsync(temporary)
        os.replace(temporary, path)
    except OSError as error:
        temporary.unlink(missing_ok=True)
        if error.filename not in (None, str(temporary), temporary) or error.errno is None:
            raise
        # A full disk or a missing folder is about the file the user named, not ours.
        raise type(error)(error.errno, error.strerror, str(path)) from None
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    _fsync_folder(path.parent)


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "w", **kwargs) -> Iterator:
    """``open(path, mode)`` for writing, atomically: the file appears complete on closing
    the block, or not at all (``mode`` "w" or "wb"; ``kwargs`` go to :func:`open`)."""
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open writes whole files: mode must be 'w' or 'wb', got {mode!r}")
    with atomic_path(path) as temporary, open(temporary, mode, **kwargs) as handle:
        yield handle


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_open(path, "w", encoding="utf-8") as handle:
        handle.write(text)


TEMPORARY_NAME = re.compile(r"\..+\.[0-9a-f]{8}\.tmp(\.[^.]+)?")
"""The names :func:`atomic_path` gives its temporary files (``.checkpoint.1a2b3c4d.tmp.npz``)."""


def remove_stale_temporaries(folder: str | os.PathLike) -> list[Path]:
    """Remove from ``folder`` the temporary files of :func:`atomic_path` that a killed
    process left (SIGKILL, power loss: no handler ran); returns them. Only for a folder
    no other process writes in now (an output folder this process holds)."""
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        if TEMPORARY_NAME.fullmatch(entry.name) and entry.is_file(follow_symlinks=False):
            with contextlib.suppress(OSError):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
    return removed


def _require_regular_or_absent(path: Path) -> None:
    """A rename onto a folder fails, and onto a device (``/dev/null``) would replace the
    device itself: only a regular file, or nothing, may be there."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return
    if stat.S_ISDIR(mode):
        raise IsADirectoryError(errno.EISDIR, "is a folder, not a file", str(path))
    if not stat.S_ISREG(mode):
        raise OSError(errno.EINVAL, "is not a regular file", str(path))


def _fsync(path: Path) -> None:
    with open(path, "rb") as handle:
        os.fsync(handle.fileno())


def _fsync_folder(folder: Path) -> None:
    """Make the rename itself durable; folders cannot be opened on every platform."""
    try:
        descriptor = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(descriptor)
    except OSError:
        pass
    finally:
        os.close(descriptor)
