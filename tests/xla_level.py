"""XLA's CPU backend optimisation level for the suite's programs (set by tests/conftest.py).

The suite compiles hundreds of programs and runs most of them a few times, so it asks
XLA for level 0, whose compile takes about half the CPU time of the default's; the
package's users get XLA's default, level 3 (the measured figures: benchmarks/RESULTS.md,
"The suite at XLA's optimisation level 0"). The machine code differs, not the program:
results move by round-off, as between CPUs of different vector widths, which every
tolerance of the suite must allow anyway. Round-off can be amplified: an adaptive
solve's step choices follow it (a drop design study's gradient moved 1e-4 relative
between levels, as between XLA's levels 2 and 3). tests/test_xla_flags.py compares a
drop at the two levels. ``XLA_FLAGS=--xla_backend_optimization_level=3 python -m pytest``
runs the suite on the users' machine code."""

import os

OPTIMIZATION_FLAG = "--xla_backend_optimization_level"

SUITE_LEVEL = 0


def use_the_suite_level() -> None:
    """Add the suite's level to ``XLA_FLAGS`` unless it names a level already. In the
    environment, before JAX's backend starts, so that the suite's subprocesses get it too."""
    flags = os.environ.get("XLA_FLAGS", "")
    if OPTIMIZATION_FLAG not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} {OPTIMIZATION_FLAG}={SUITE_LEVEL}".strip()


def at_the_suite_level() -> bool:
    """Whether this process's ``XLA_FLAGS`` asks for :data:`SUITE_LEVEL`."""
    return f"{OPTIMIZATION_FLAG}={SUITE_LEVEL}" in os.environ.get("XLA_FLAGS", "").split()


def without_the_level(flags: str) -> str:
    """``flags`` without any optimisation-level flag: XLA's default level, the other flags kept."""
    return " ".join(flag for flag in flags.split() if not flag.startswith(f"{OPTIMIZATION_FLAG}="))
