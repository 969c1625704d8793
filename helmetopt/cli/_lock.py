"""One run per output folder: an exclusive lock on ``DIR/.helmetopt.lock``.

The lock is an ``flock`` on that file, which the kernel releases when its process ends
however it ends (SIGKILL included), so a lock left by a dead run never blocks the next
one: the file's record (PID, host, start time, command) tells a second run who holds
the folder, and a record left behind by a killed run is taken over, with a notice.
POSIX only (``fcntl``); on network file systems ``flock`` is as good as their locking.
"""

import contextlib
import datetime
import errno
import fcntl
import json
import os
import socket
import sys
from collections.abc import Iterator
from pathlib import Path

from .._validate import InputError

LOCK_NAME = ".helmetopt.lock"


def check_output_folder(folder: str | os.PathLike, outputs=(), flag: str = "--out") -> Path:
    """``folder`` as a :class:`~pathlib.Path`, after checking up front (before any long
    computation) that it is, or can be, a folder and that none of the ``outputs`` (file
    names in it) is a folder; one-line :class:`InputError` naming the path otherwise."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{flag} {folder} exists and is not a folder; give a folder path")
    for name in outputs:
        if (folder / name).is_dir():
            raise InputError(f"{folder / name} is a folder, but this command writes a file there; move it away")
    return folder


@contextlib.contextmanager
def hold_output_folder(folder: str | os.PathLike, outputs=(), flag: str = "--out") -> Iterator[Path]:
    """Create ``folder`` if needed and hold it for this process while the block runs.

    A folder held by a live process raises :class:`InputError` ("... is in use by PID
    n on host (started ...)"). A folder this call created and that is empty when the
    block ends (a run refused before writing anything) is removed again."""
    folder = check_output_folder(folder, outputs, flag)
    created = not folder.exists()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise InputError(f"cannot create output folder {folder}: {error.strerror}") from None
    path = folder / LOCK_NAME
    handle = _acquire(path, folder)
    try:
        yield folder
    finally:
        with contextlib.suppress(OSError):
            path.unlink()
        handle.close()
        if created:
            with contextlib.suppress(OSError):
                folder.rmdir()  # only succeeds when empty


def _acquire(path: Path, folder: Path):
    """An open lock file that this process holds ``flock`` on, with our record in it."""
    while True:
        try:
            handle = open(path, "a+", encoding="utf-8", errors="replace")
        except OSError as error:
            raise InputError(f"cannot write in output folder {folder}: {error.strerror}") from None
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as error:
            handle.close()
            if error.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise InputError(f"cannot lock output folder {folder}: {error.strerror}") from None
            raise InputError(f"{folder} is in use by {_holder(path)}; wait for it or use another --out") from None
        # The holder before us may have removed the file between our open and our lock:
        # then we hold a lock on a file nobody else can see, and must start over.
        try:
            same = os.path.samestat(os.fstat(handle.fileno()), os.stat(path))
        except FileNotFoundError:
            same = False
        if same:
            break
        handle.close()
    handle.seek(0)
    # A record is removed on release, so one that is still there belongs to a run that
    # was killed: the kernel dropped its lock, and its folder is ours now.
    previous = _record(handle.read())
    if previous:
        sys.stderr.write(f"helmetopt: taking over {folder} left by a killed run, {_who(previous)}\n")
    handle.seek(0)
    handle.truncate()
    handle.write(json.dumps(_own_record()) + "\n")
    handle.flush()
    return handle


def _own_record() -> dict:
    return {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "started": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "command": " ".join(["helmetopt", *sys.argv[1:]]) if sys.argv else "helmetopt",
    }


def _record(text: str) -> dict:
    try:
        record = json.loads(text)
    except json.JSONDecodeError:
        return {}
    return record if isinstance(record, dict) else {}


def _holder(path: Path) -> str:
    try:
        record = _record(path.read_text(encoding="utf-8", errors="replace"))
    except OSError:
        record = {}
    return _who(record) if record else "another process (it is starting)"


def _who(record: dict) -> str:
    return f"PID {record.get('pid')} on {record.get('host')} (started {record.get('started')}: {record.get('command')})"
