"""One run per output folder, recorded: ``DIR/run.json``.

A command that writes result files into a folder (``optimize``, ``pareto``, ``sweep``)
first moves the previous run's result files into ``DIR/previous/`` (with that run's
``run.json``; an older ``previous/`` is removed once this run has done something), so no
file of an older run sits beside this run's. It writes ``run.json`` with ``"status":
"running"`` at the start and, however it ends, its status (``succeeded``,
``infeasible``, ``failed``, ``interrupted``), exit code, end time and the files it
wrote. A run refused for its input (exit 2) before it wrote a result puts everything
back, as if it had not run. Files that are not results stay: the checkpoint a later run
resumes from, the folder's lock.

A reader of a folder's design (``evaluate --design``, ``export-lsdyna``, ...) calls
:func:`check_design_file`: a file the folder's last run did not write is refused (exit
2), one from a run that did not succeed is used with one line on stderr.
"""

import datetime
import json
import os
import shlex
import shutil
import sys
from pathlib import Path

from .._atomic import remove_stale_temporaries, write_text_atomic
from .._errors import InputError
from ._lock import LOCK_NAME

RUN_FILE = "run.json"
PREVIOUS_FOLDER = "previous"
STATUS_BY_EXIT = {0: "succeeded", 4: "infeasible", 130: "interrupted"}
"""Exit code -> ``run.json`` status (any other code: ``failed``)."""


def _now() -> str:
    return datetime.datetime.now().astimezone().isoformat(timespec="seconds")


class RunRecord:
    """The ``run.json`` of one command's run in ``folder``, whose result files are
    ``outputs`` (names in it; ``kept`` of them are not moved aside, e.g. a checkpoint);
    ``arguments``: the command line's, after ``helmetopt``."""

    def __init__(self, folder: Path, outputs, kept=(), created: bool = False, arguments=()):
        self.folder, self.outputs, self.kept, self.created = folder, tuple(outputs), tuple(kept), created
        command = shlex.join(["helmetopt", *arguments])
        self.record = {"command": command, "status": "running", "started": _now(), "pid": os.getpid()}

    def start(self) -> None:
        """Remove the temporary files a killed run left, move the previous run's results
        aside and write ``run.json`` as running."""
        if stale := remove_stale_temporaries(self.folder):
            sys.stderr.write(f"helmetopt: removed {len(stale)} temporary files a killed run left in {self.folder}\n")
        for left in self.folder.glob(f".{PREVIOUS_FOLDER}.*.old"):  # a killed run's set-aside previous/
            shutil.rmtree(left, ignore_errors=True)
        old = _read_record(self.folder / RUN_FILE)
        names = set(self.outputs) | set(old.get("files", []) if isinstance(old.get("files"), list) else [])
        self.moved = [
            name
            for name in sorted(names - set(self.kept))
            if isinstance(name, str) and "/" not in name and (self.folder / name).is_file()
        ]
        if (self.folder / RUN_FILE).exists():
            self.moved.append(RUN_FILE)
        self.older = None
        if self.moved:
            previous = self.folder / PREVIOUS_FOLDER
            if previous.exists():  # kept until this run is known to have done something
                self.older = self.folder / f".{PREVIOUS_FOLDER}.{os.getpid()}.old"
                os.replace(previous, self.older)
            previous.mkdir()
            for name in self.moved:
                os.replace(self.folder / name, previous / name)
        self._write()

    def finish(self, code: int) -> None:
        """Record how the run ended (exit ``code``) and the result files it left. A run
        refused for its input (exit 2) that wrote no result puts the previous run's files
        and record back: a refused command leaves the folder as it was."""
        files = [name for name in self.outputs if (self.folder / name).is_file()]
        if code == 2 and not set(files) - set(self.kept):
            self._undo()
            return
        if self.older is not None:
            shutil.rmtree(self.older, ignore_errors=True)
        self.record.update(status=STATUS_BY_EXIT.get(code, "failed"), exit_code=code, ended=_now(), files=files)
        if self.created and not any(p.name not in (RUN_FILE, LOCK_NAME) for p in self.folder.iterdir()):
            # Stopped before it wrote anything, in a folder of its own: the folder goes (the lock's rule).
            (self.folder / RUN_FILE).unlink(missing_ok=True)
            return
        try:
            self._write()
        except OSError as error:  # a full disk must not hide the run's own exit code
            sys.stderr.write(f"helmetopt: cannot write {self.folder / RUN_FILE}: {error.strerror or error}\n")

    def _undo(self) -> None:
        previous = self.folder / PREVIOUS_FOLDER
        try:
            (self.folder / RUN_FILE).unlink(missing_ok=True)
            for name in self.moved:
                os.replace(previous / name, self.folder / name)
            if self.moved:
                previous.rmdir()
            if self.older is not None:
                os.replace(self.older, previous)
        except OSError as error:
            sys.stderr.write(f"helmetopt: cannot put the previous run's files back from {previous}: {error}\n")

    def _write(self) -> None:
        write_text_atomic(self.folder / RUN_FILE, json.dumps(self.record, indent=2) + "\n")


def _read_record(path: Path) -> dict:
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return record if isinstance(record, dict) else {}


_warned: set[Path] = set()
"""Files warned about in this command (a command may read its design more than once)."""


def forget_warnings() -> None:
    """A new command starts: warn about its files again."""
    _warned.clear()


def check_design_file(path) -> None:
    """Refuse (:class:`InputError`) a result file that the last run in its folder did
    not write, and say in one stderr line when that run did not succeed; a folder
    without ``run.json`` (a file copied elsewhere, an older helmetopt) is not checked."""
    path = Path(path)
    record = _read_record(path.parent / RUN_FILE)
    if not record or not path.is_file() or path.resolve() in _warned:
        return
    who = f"{record.get('command', 'helmetopt')!r}, started {record.get('started')}"
    files = record.get("files")
    status = record.get("status")
    if status == "running":
        _warned.add(path.resolve())
        sys.stderr.write(
            f"helmetopt: warning: {path.parent / RUN_FILE} says its run ({who}) is still running or was killed; "
            f"{path.name} may be from it\n"
        )
        return
    if isinstance(files, list) and path.name not in files:
        raise InputError(
            f"{path} was not written by the last run in its folder ({who}, {status}; see {path.parent / RUN_FILE}): "
            "it is left from an older run; re-run the command or give another file"
        )
    if status != "succeeded":
        _warned.add(path.resolve())
        sys.stderr.write(
            f"helmetopt: warning: {path} is from a run that ended {status} (exit {record.get('exit_code')}; "
            f"{path.parent / RUN_FILE})\n"
        )


def read_checked_design(path):
    """:func:`helmetopt.io.design.read_design` of ``path`` after :func:`check_design_file`:
    how every command reads a design file."""
    from ..io.design import read_design

    check_design_file(path)
    return read_design(path)


def read_checked_any_design(path):
    """:func:`helmetopt.io.liner_design.read_any_design` of ``path`` after
    :func:`check_design_file`: a liner design or a per-location design, as the file is."""
    from ..io.liner_design import read_any_design

    check_design_file(path)
    return read_any_design(path)
