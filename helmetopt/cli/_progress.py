"""Progress of long phases on stderr (stdout carries the result); ``--quiet`` silences it.

On a terminal a phase's line counts its seconds while it runs; elsewhere (a log file, a
pipe) each phase writes one line when it starts and one when it ends.
"""

import contextlib
import sys
import threading
import time

from .. import _interrupt
from . import _cache

_quiet = False


def set_quiet(quiet: bool) -> None:
    global _quiet
    _quiet = quiet


def enabled() -> bool:
    return not _quiet


def say(line: str) -> None:
    """One line on stderr, unless quiet; a Ctrl-C pressed before it ends the run here
    (:func:`helmetopt._interrupt.check`), had a callback swallowed it."""
    _interrupt.check()
    if not _quiet:
        sys.stderr.write(line + "\n")
        sys.stderr.flush()


def _compile_note(compiles: str | None) -> str:
    if compiles is None:
        return ""
    if _cache.compiled_before(compiles):
        return " (compiled before: loading from the cache)"
    if not _cache.active():
        return " (compiling; the cache is off)"
    return " (compiling: first run only; cached afterwards)"


@contextlib.contextmanager
def phase(label: str, compiles: str | None = None):
    """Report ``label`` while the block runs and its duration when it ends.

    ``compiles`` names what the block compiles (e.g. ``"drop"``): the line then says
    whether this is a first, compiling run or one the cache will serve."""
    start = time.perf_counter()
    stop = threading.Event()
    ticker = None
    text = f"{label}{_compile_note(compiles)}"
    if not _quiet:
        if sys.stderr.isatty():

            def tick():
                while not stop.wait(1.0):
                    sys.stderr.write(f"\r{text} ... {time.perf_counter() - start:.0f} s")
                    sys.stderr.flush()

            sys.stderr.write(f"{text} ...")
            sys.stderr.flush()
            ticker = threading.Thread(target=tick, daemon=True)
            ticker.start()
        else:
            say(f"{text} ...")
    try:
        _interrupt.check()
        yield
        _interrupt.check()
    finally:
        stop.set()
        if ticker is not None:
            ticker.join()
            sys.stderr.write("\r")
        if not _quiet:
            failed = sys.exc_info()[0] is not None
            say(f"{label}: {'stopped' if failed else 'done'} in {time.perf_counter() - start:.1f} s")
    if compiles is not None:
        _cache.remember_compiled(compiles)


class Counter:
    """``label i/total`` for a loop of ``total`` steps: rewritten in place on a terminal,
    about every tenth step elsewhere."""

    def __init__(self, label: str, total: int):
        self.label, self.total, self.done = label, total, 0
        self._start = time.perf_counter()
        self._tty = sys.stderr.isatty()

    def step(self, count: int = 1) -> None:
        self.done += count
        if _quiet:
            return
        elapsed = time.perf_counter() - self._start
        line = f"{self.label} {self.done}/{self.total} ({elapsed:.0f} s)"
        if self._tty:
            sys.stderr.write("\r" + line + ("\n" if self.done >= self.total else ""))
            sys.stderr.flush()
        elif self.done >= self.total or self.done % max(1, self.total // 10) == 0:
            say(line)
