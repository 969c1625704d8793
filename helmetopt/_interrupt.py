"""Ctrl-C that is never lost.

Python turns SIGINT into a :class:`KeyboardInterrupt` at the next bytecode of the main
thread. While the main thread is inside XLA (compiling, or running a program), that next
bytecode can be a Python callback XLA makes (a host callback, a compile-time hook): the
exception is raised there, XLA catches it as a callback's error, and the run carries on
as if no key had been pressed. While a module is being imported the exception is worse:
raised inside a C extension's initialisation (jaxlib's) it becomes an ImportError, or
leaves the extension half-built and the process crashes (SIGSEGV) moments later. So the
handler :func:`install` puts in place records the press, raises it only when no import
is under way, and :func:`check`, called after the command line's imports, at the loop's
iterations and at every progress line, raises it where Python code will see it. A second
Ctrl-C while the first is still pending ends the process at once (exit 130), for a
compile that takes minutes.

Pure Python, no JAX: the command line installs it before importing anything heavy.
"""

import os
import signal
import sys

EXIT_INTERRUPTED = 130
"""128 + SIGINT, as a shell reports a command stopped by Ctrl-C."""

_pending = False


def install():
    """From now on, Ctrl-C raises :class:`KeyboardInterrupt` as Python's own handler
    does, and is remembered until :func:`clear`. Returns the handler it replaced (for
    :func:`restore`). Only where Python's own handler is in place, on the main thread: a
    process started with SIGINT ignored (a background job of a script, ``nohup``) keeps
    ignoring it, as every program does."""
    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        return None
    try:
        return signal.signal(signal.SIGINT, _handler)
    except ValueError:  # not the main thread (a library caller's worker): Python's own handler stays
        return None


def restore(previous) -> None:
    """Put back the handler :func:`install` replaced (None: it replaced none)."""
    if previous is not None:
        signal.signal(signal.SIGINT, previous)


def _handler(signum, frame) -> None:
    global _pending
    if _pending:
        sys.stderr.write("helmetopt: interrupted twice; stopped at once (files are whole or absent)\n")
        sys.stderr.flush()
        os._exit(EXIT_INTERRUPTED)
    _pending = True
    if not _importing(frame):
        raise KeyboardInterrupt


def _importing(frame) -> bool:
    """Whether the interrupted code runs inside an import (the import system's frames
    are on the stack)."""
    while frame is not None:
        if frame.f_code.co_filename.startswith("<frozen importlib"):
            return True
        frame = frame.f_back
    return False


def pending() -> bool:
    """Whether Ctrl-C was pressed since :func:`clear` (and may have been swallowed)."""
    return _pending


def check() -> None:
    """Raise :class:`KeyboardInterrupt` if Ctrl-C was pressed and not yet handled: a
    point where an interrupt that a callback swallowed surfaces."""
    if _pending:
        raise KeyboardInterrupt


def clear() -> None:
    """Forget a press: a command starts, or has reported its interruption."""
    global _pending
    _pending = False
