"""Shared CLI plumbing: argument types that reject bad input, JSON output, exit codes,
output folders held for a command's run, and the one place where a command's errors,
Ctrl-C and a closed stdout become a line and an exit code."""

import argparse
import contextlib
import json
import math
import os
import sys

from .._validate import InputError
from ..io.jsonable import to_jsonable
from ..io.lock import hold_output_folder
from ..optimize.checkpoint import OptimizationInterrupted

EXIT_BAD_INPUT = 2
EXIT_SOLVER_FAILURE = 3
EXIT_INTERRUPTED = 130
"""128 + SIGINT, as a shell reports a command stopped by Ctrl-C."""
EXIT_BROKEN_PIPE = 141
"""128 + SIGPIPE, as a shell reports a command whose reader went away (``| head``)."""

_HELD: list[contextlib.ExitStack] = []


def positive_float(name: str, unit: str):
    """argparse type: a finite float > 0, with an error naming ``name`` and ``unit``."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number in {unit}, got {text!r}") from None
        if not math.isfinite(value) or value <= 0:
            raise argparse.ArgumentTypeError(f"{name} must be > 0 {unit}, got {text}")
        return value

    return parse


def emit(payload: dict, as_json: bool, render) -> None:
    """Print ``payload`` as one JSON object, or the readable text ``render(payload)``."""
    if as_json:
        json.dump(to_jsonable(payload), sys.stdout)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(render(to_jsonable(payload)) + "\n")


def fail(message: str, code: int = EXIT_BAD_INPUT) -> None:
    """One-line error on stderr and exit: no traceback reaches a user for bad input."""
    sys.stderr.write(f"helmetopt: error: {message}\n")
    raise SystemExit(code)


def hold_out(folder, outputs=(), flag: str = "--out"):
    """Hold the output ``folder`` for the rest of the command (:func:`run_command`
    releases it), after checking it and the ``outputs`` it will hold up front; a folder
    in use by another run stops the command with exit 2. Returns the folder's Path."""
    if not _HELD:
        raise RuntimeError("hold_out works inside run_command")
    return _HELD[-1].enter_context(hold_output_folder(folder, outputs, flag))


def run_command(args) -> int:
    """``args.run(args)``, with every way it can end as one line and an exit code: bad
    input or an OS error on a path (2), Ctrl-C (130; an interrupted optimisation says
    where its checkpoint is), a reader that closed stdout (141, silently)."""
    with contextlib.ExitStack() as held:
        _HELD.append(held)
        try:
            code = args.run(args) or 0
            sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit
            return code
        except InputError as error:
            fail(str(error))
        except OptimizationInterrupted as stop:
            where = (
                f"checkpoint saved in {stop.checkpoint}; re-run the same command to resume"
                if stop.checkpoint is not None
                else "no checkpoint was kept ([output] checkpoint = false)"
            )
            fail(f"interrupted at iteration {stop.iteration}; {where}", EXIT_INTERRUPTED)
        except KeyboardInterrupt:
            fail("interrupted; the files it wrote are whole (each is written whole or not at all)", EXIT_INTERRUPTED)
        except BrokenPipeError:
            _silence_stdout()
            raise SystemExit(EXIT_BROKEN_PIPE) from None
        except OSError as error:
            fail(_os_error_text(error))
        finally:
            _HELD.pop()


def _os_error_text(error: OSError) -> str:
    where = " -> ".join(str(name) for name in (error.filename, error.filename2) if name is not None)
    reason = error.strerror or str(error)
    return f"{where}: {reason}" if where else reason


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's last flush on exit does not
    raise a second BrokenPipeError."""
    try:
        descriptor = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        return
    with contextlib.suppress(OSError):
        os.dup2(os.open(os.devnull, os.O_WRONLY), descriptor)
