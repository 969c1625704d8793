"""Shared CLI plumbing: argument types that reject bad input, JSON output, exit codes."""

import argparse
import json
import math
import sys

from ..io.jsonable import to_jsonable

EXIT_BAD_INPUT = 2
EXIT_SOLVER_FAILURE = 3
EXIT_INFEASIBLE = 4
"""``optimize`` found no design that meets every constraint (it writes the least
infeasible one to ``design_infeasible.json``)."""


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
