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
iterations and at every progress line, raises it where Python code will see it. Where
Python itself swallows the exception (a garbage-collector callback, such as jaxlib's, or a
``__del__``: "Exception ignored in ..." and a traceback on stderr), the handler's
:func:`sys.unraisablehook` keeps quiet about it, since the press stays pending. A second
Ctrl-C while the first is still pending ends the process at once (exit 130), for a
compile that takes minutes.

Pure Python, no JAX: the command line installs it before importing anything heavy,
and before that, from the package's first line, a handler that only records the press
(:func:`install_at_start`). What Python does before that line (its own start-up and
``site``, some 10-100 ms) is Python's: a Ctrl-C there ends the process as it ends any
Python program.
"""

import os
import signal
import sys

EXIT_INTERRUPTED = 130
"""128 + SIGINT, as a shell reports a command stopped by Ctrl-C."""

_pending = False


def install_at_start() -> None:
    """At the command line's first line (the package's import, when this process is
    the ``helmetopt`` command): until :func:`install`, Ctrl-C is only recorded, never
    raised, so that it cannot end the start-up's imports with a traceback; the command
    then reports it (exit 130, one line). A library import installs nothing."""
    if _is_command_line() and signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        try:
            signal.signal(signal.SIGINT, _record)
        except ValueError:  # not the main thread
            pass


def _is_command_line() -> bool:
    """Whether this process runs the command line: ``python -m helmetopt`` (whose
    package is imported while ``sys.argv[0]`` is ``-m``) or the console script."""
    program = sys.argv[0] if sys.argv else ""
    if program == "-m":
        given = sys.orig_argv
        return any(word == "-m" and given[i + 1 : i + 2] == ["helmetopt"] for i, word in enumerate(given))
    return os.path.basename(program).split(".")[0].removesuffix("-script") == "helmetopt"


def pressed_at_start() -> bool:
    """Whether Ctrl-C was pressed while only :func:`install_at_start`'s handler was in place."""
    return _pending and signal.getsignal(signal.SIGINT) is _record


def install():
    """From now on, Ctrl-C raises :class:`KeyboardInterrupt` as Python's own handler
    does, and is remembered until :func:`clear`. Returns the handler it replaced (for
    :func:`restore`). Only where Python's own handler (or :func:`install_at_start`'s) is
    in place, on the main thread: a process started with SIGINT ignored (a background
    job of a script, ``nohup``) keeps ignoring it, as every program does."""
    if signal.getsignal(signal.SIGINT) not in (signal.default_int_handler, _record):
        return None
    try:
        previous = signal.signal(signal.SIGINT, _handler)
    except ValueError:  # not the main thread (a library caller's worker): Python's own handler stays
        return None
    if sys.unraisablehook is not _quiet_about_pending_interrupts:
        global _unraisablehook
        _unraisablehook = sys.unraisablehook
        sys.unraisablehook = _quiet_about_pending_interrupts
    return previous


_unraisablehook = sys.unraisablehook


def _quiet_about_pending_interrupts(unraisable) -> None:
    """``sys.unraisablehook``: an interrupt that Python swallowed where it cannot raise
    (a gc callback, ``__del__``) is still pending and surfaces at the next :func:`check`,
    so it prints nothing; anything else goes to the hook that was in place."""
    if isinstance(unraisable.exc_value, KeyboardInterrupt) and _pending:
        return
    _unraisablehook(unraisable)


def restore(previous) -> None:
    """Put back the handler :func:`install` replaced (None: it replaced none), and the
    unraisable-exception hook."""
    if previous is not None:
        signal.signal(signal.SIGINT, previous)
        if sys.unraisablehook is _quiet_about_pending_interrupts:
            sys.unraisablehook = _unraisablehook


def _record(signum, frame) -> None:
    global _pending
    if _pending:
        sys.stderr.write("helmetopt: interrupted twice; stopped at once (files are whole or absent)\n")
        sys.stderr.flush()
        os._exit(EXIT_INTERRUPTED)
    _pending = True


def _handler(signum, frame) -> None:
    _record(signum, frame)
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
