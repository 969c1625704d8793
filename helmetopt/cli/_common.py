"""Shared CLI plumbing: argument types that reject bad input, JSON output, exit codes,
output folders held for a command's run, and the one place where a command's errors,
Ctrl-C and a closed stdout become a line and an exit code.

Nothing here imports JAX, NumPy or Matplotlib at module import: every command module
builds its parser from these, and ``helmetopt --help`` must not pay for them.
"""

import argparse
import contextlib
import ctypes
import importlib
import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from .._errors import InputError, OptimizationInterrupted

EXIT_BAD_INPUT = 2
EXIT_SOLVER_FAILURE = 3
EXIT_INFEASIBLE = 4
"""``optimize`` found no design that meets every constraint (it writes the least
infeasible one to ``design_infeasible.json``)."""
EXIT_INTERRUPTED = 130
"""128 + SIGINT, as a shell reports a command stopped by Ctrl-C."""
EXIT_BROKEN_PIPE = 141
"""128 + SIGPIPE, as a shell reports a command whose reader went away (``| head``)."""

_HELD: list[contextlib.ExitStack] = []
COMMAND_LINE: list[str] = []
"""The arguments of the running ``helmetopt`` (set by :func:`helmetopt.cli.main.main`;
``sys.argv`` would be the test runner's for a call in process), for ``run.json``."""
_leave_at_once = False


def positive_float(name: str, unit: str, quantity: str | None = None):
    """argparse type: a finite float > 0, with an error naming ``name`` and ``unit``.

    With ``quantity`` (a key of :data:`helmetopt._plausibility.RANGES`, such as
    ``"stroke_m"``) the value must also be plausible, which catches a unit slip such as
    a stroke in millimetres given as metres."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number in {unit}, got {text!r}") from None
        if not math.isfinite(value) or value <= 0:
            raise argparse.ArgumentTypeError(f"{name} must be > 0 {unit}, got {text}")
        if quantity is not None:
            from .._plausibility import implausible

            if (message := implausible(quantity, value)) is not None:
                raise argparse.ArgumentTypeError(message)
        return value

    return parse


class LazyChoices(Sequence):
    """argparse ``choices`` read from ``module.attribute`` on first use, so that building
    the parser imports nothing heavy; checking a value or printing the command's help
    loads the module (which running the command loads anyway). Give the argument a
    ``metavar``: argparse lists the choices of one without it while adding it; name
    them in the help with ``%(choices)s``."""

    def __init__(self, module: str, attribute: str, sort: bool = False, extra: tuple = ()):
        self._where = (module, attribute, sort, extra)
        self._names = None

    def _load(self) -> tuple:
        if self._names is None:
            module, attribute, sort, extra = self._where
            names = getattr(importlib.import_module(module), attribute)
            self._names = (*(sorted(names) if sort else names), *extra)
        return self._names

    def __getitem__(self, index):
        return self._load()[index]

    def __len__(self) -> int:
        return len(self._load())

    def __contains__(self, value) -> bool:
        return value in self._load()

    def __iter__(self):
        return iter(self._load())


def emit(payload: dict, as_json: bool, render) -> None:
    """Print ``payload`` as one JSON object, or the readable text ``render(payload)``."""
    from ..io.jsonable import to_jsonable

    if as_json:
        json.dump(to_jsonable(payload), sys.stdout)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(render(to_jsonable(payload)) + "\n")


@contextlib.contextmanager
def stdout_to_stderr():
    """Send everything written to file descriptor 1 (C libraries included, such as
    IPOPT's banner) to stderr while the block runs, so that ``--json`` keeps stdout to
    the one JSON object."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        sys.stdout.flush()
        ctypes.CDLL(None).fflush(None)  # C's stdout buffer, or it would reach stdout later
        os.dup2(saved, 1)
        os.close(saved)


def fail(message: str, code: int = EXIT_BAD_INPUT) -> None:
    """One-line error on stderr and exit: no traceback reaches a user for bad input."""
    sys.stderr.write(f"helmetopt: error: {message}\n")
    raise SystemExit(code)


def refuse_invalid(metrics, labels, what: str, **rules) -> None:
    """Exit 3 with one line if ``metrics`` (name -> per-test values, tests named by
    ``labels``) break a rule of :func:`helmetopt.scenarios.result_checks.result_problems`
    (``rules`` go to it): no command reports a number its solver did not really produce."""
    from ..scenarios.result_checks import problems_text, result_problems

    problems = result_problems(metrics, labels, **rules)
    if problems:
        fail(problems_text(problems, what), EXIT_SOLVER_FAILURE)


def hold_out(folder, outputs=(), flag: str = "--out", kept=()):
    """Hold the output ``folder`` for the rest of the command (:func:`run_command`
    releases it), after checking it and the ``outputs`` it will hold up front; a folder
    in use by another run stops the command with exit 2. The previous run's ``outputs``
    (except ``kept``, such as a checkpoint) move to ``previous/`` and ``run.json``
    records this run (:mod:`helmetopt.cli._runs`). Returns the folder's Path."""
    from ._lock import hold_output_folder
    from ._runs import RunRecord

    if not _HELD:
        raise RuntimeError("hold_out works inside run_command")
    created = not Path(folder).exists()
    held = _HELD[-1].enter_context(hold_output_folder(folder, outputs, flag))
    record = RunRecord(held, outputs, kept, created, COMMAND_LINE)
    record.start()
    _RUNS.append(record)
    return held


def plot_folder(folder: str | None, outputs: tuple[str, ...]):
    """The ``--plot DIR`` folder as a Path (None without the flag), checked up front: it
    is, or can be, a folder, and none of the ``outputs`` (PNG names) is a folder. It is
    created when the plots are written."""
    from ._lock import check_output_folder

    return None if folder is None else check_output_folder(folder, outputs, "--plot")


def leave_at_once_on_failure() -> None:
    """From now on, a command that fails ends its process at once, skipping the
    interpreter's exit handlers. For one process of a distributed run: JAX's exit
    handler waits in a shutdown barrier (up to 5 min) for the other processes, which
    wait for this one's statistics, so a failed process would hold the whole run."""
    global _leave_at_once
    _leave_at_once = True


def run_command(args) -> int:
    """``args.run(args)``, with every way it can end as one line and an exit code: bad
    input or an OS error on a path (2), Ctrl-C (130; an interrupted optimisation says
    where its checkpoint is), a reader that closed stdout (141, silently)."""
    try:
        return _run_command(args)
    except SystemExit as stop:
        if _leave_at_once and stop.code not in (0, None):
            _exit_now(stop.code if isinstance(stop.code, int) else 1)
        raise
    except BaseException:
        if _leave_at_once:
            import traceback

            traceback.print_exc()
            _exit_now(1)
        raise


def _exit_now(code: int) -> None:
    with contextlib.suppress(Exception):
        sys.stdout.flush()
    with contextlib.suppress(Exception):
        sys.stderr.flush()
    os._exit(code)


def _run_command(args) -> int:
    from ._runs import forget_warnings

    forget_warnings()
    with contextlib.ExitStack() as held:
        _HELD.append(held)
        runs = len(_RUNS)
        try:
            code = _run_reported(args)
        except SystemExit as stop:
            _finish_runs(runs, stop.code if isinstance(stop.code, int) else 1)
            raise
        except BaseException:
            _finish_runs(runs, 1)
            raise
        finally:
            _HELD.pop()
            _INTERRUPTED.clear()
        _finish_runs(runs, code)
        return code


_RUNS: list = []
"""The run records (:class:`~helmetopt.cli._runs.RunRecord`) of the folders the running
commands hold."""


def _finish_runs(first: int, code: int) -> None:
    while len(_RUNS) > first:
        _RUNS.pop().finish(code)


def _run_reported(args) -> int:
    """``args.run(args)``, every way it can end but success a SystemExit with its line."""
    from .. import _interrupt

    try:
        try:
            code = args.run(args) or 0
            sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit
            _interrupt.check()  # a Ctrl-C that a callback swallowed still ends the run as one
            return code
        except InputError as error:
            fail(str(error))
        except OptimizationInterrupted as stop:
            fail(_resume_without_no_resume(interrupted_text(stop), args), EXIT_INTERRUPTED)
        except KeyboardInterrupt:
            _interrupted(args)
        except BrokenPipeError:
            _silence_stdout()
            raise SystemExit(EXIT_BROKEN_PIPE) from None
        except OSError as error:
            fail(_os_error_text(error))
        except Exception:
            # A Ctrl-C raised inside a C extension's import or an XLA callback comes back
            # as that library's error (ImportError, XlaRuntimeError): still a Ctrl-C.
            if _interrupt.pending():
                _interrupted(args)
            raise
    finally:
        _interrupt.clear()


def _interrupted(args) -> None:
    if _INTERRUPTED:
        fail(_resume_without_no_resume(interrupted_text(_INTERRUPTED[-1]), args), EXIT_INTERRUPTED)
    fail("interrupted; the files it wrote are whole (each is written whole or not at all)", EXIT_INTERRUPTED)


_INTERRUPTED: list[OptimizationInterrupted] = []


def on_interrupt(stop: OptimizationInterrupted) -> None:
    """From now on (to the end of the command), a plain Ctrl-C is reported as ``stop``:
    for a command's phases after its optimisation (writing, plotting), whose
    checkpoint and result the loop can no longer name."""
    _INTERRUPTED[:] = [stop]


def _resume_without_no_resume(text: str, args) -> str:
    """A command run with ``--no-resume`` would discard its checkpoint again."""
    if getattr(args, "no_resume", False):
        return text.replace("re-run the same command", "re-run the same command without --no-resume")
    return text


def interrupted_text(stop: OptimizationInterrupted) -> str:
    """One line for an optimisation stopped by Ctrl-C: where it stopped, where its
    checkpoint or result is, and the command that continues it."""
    checkpoint, result = stop.checkpoint, stop.result

    def again(what: str = "") -> str:
        if checkpoint is None:
            return "no checkpoint was kept ([output] checkpoint = false), so re-running the same command starts again"
        if stop.phase in ("setup", "optimising"):
            return f"re-run the same command to resume from {checkpoint}"
        # The loop has finished and saved its last state there.
        return f"re-run the same command {what}: it resumes from {checkpoint} and runs no more iterations"

    if stop.phase == "setup":
        if checkpoint is not None and not Path(checkpoint).exists():
            return "interrupted before the first iteration (building the problem); re-run the same command to start"
        return f"interrupted before the first iteration (building the problem); {again()}"
    if stop.phase == "optimising":
        where = f"checkpoint saved in {checkpoint}" if checkpoint is not None else "nothing was saved"
        return f"interrupted at iteration {stop.iteration}; {where}; {again()}"
    if stop.phase == "scoring":
        return f"interrupted while scoring the designs after {stop.iteration} iterations; {again('to score them')}"
    if stop.phase == "writing":
        return (
            f"interrupted while writing the results to {result} (each file is whole or absent); "
            f"{again('to write them')}"
        )
    return (
        f"interrupted after writing the design to {result}, before the plots and report; "
        f"score it with helmetopt evaluate --design {result}, or {again('to redo them')}"
    )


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
