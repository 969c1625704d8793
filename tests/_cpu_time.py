"""Opt-in pytest plugin: CPU seconds (user + sys of the test process) per test phase.

``python -m pytest -p tests._cpu_time -n 0 -p no:randomly tests/test_x.py`` prints the
40 costliest phases and each file's total at the end. CPU time, not wall time, because
on a shared host wall time measures the other jobs too; XLA compiles on threads of the
test's own process, so ``RUSAGE_SELF`` counts them; a test's subprocesses count once
they end (``RUSAGE_CHILDREN``). Under pytest-xdist each worker measures its own tests and
the controller prints nothing; with ``HELMETOPT_CPU_TIME_DIR`` set, every process also
writes its figures to ``cpu-<worker>.json`` there (for a whole ``-n auto`` run): rows of
node id, phase, CPU seconds and wall seconds (a phase whose wall time is well above its
CPU time waits: on a sleep, a timeout or the other worker). With
``-n 0``, setting ``PYTEST_XDIST_TESTRUNUID`` to a fresh value gives the process the
run's shared XLA cache (tests/conftest.py) as a worker of the suite has it.
"""

import collections
import contextlib
import json
import os
import resource
import time
from pathlib import Path

import pytest

_phases: dict[tuple[str, str], float] = {}
_walls: dict[tuple[str, str], float] = {}


def _cpu_s() -> float:
    """This process's CPU seconds and those of its finished child processes (a test's
    subprocesses)."""
    mine = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return mine.ru_utime + mine.ru_stime + children.ru_utime + children.ru_stime


@contextlib.contextmanager
def _measured(nodeid: str, phase: str):
    """Records the CPU and wall seconds of the block as ``phase`` of test ``nodeid``."""
    start, wall = _cpu_s(), time.perf_counter()
    yield
    _phases[(nodeid, phase)] = _cpu_s() - start
    _walls[(nodeid, phase)] = time.perf_counter() - wall


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_setup(item):
    with _measured(item.nodeid, "setup"):
        yield


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_call(item):
    with _measured(item.nodeid, "call"):
        yield


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_teardown(item):
    with _measured(item.nodeid, "teardown"):
        yield


def pytest_terminal_summary(terminalreporter):
    if not _phases:
        return
    write = terminalreporter.write_line
    write("")
    write("CPU seconds per test phase (user + sys), costliest 40:")
    for (nodeid, phase), seconds in sorted(_phases.items(), key=lambda kv: -kv[1])[:40]:
        write(f"{seconds:8.2f}s {phase:8s} {nodeid}")
    per_file = collections.Counter()
    for (nodeid, _), seconds in _phases.items():
        per_file[nodeid.split("::", 1)[0]] += seconds
    write("CPU seconds per file:")
    for path, seconds in per_file.most_common():
        write(f"{seconds:8.2f}s {path}")
    write(f"{sum(per_file.values()):8.2f}s in all (process total {_cpu_s():.2f}s)")


def pytest_sessionfinish(session):
    folder = os.environ.get("HELMETOPT_CPU_TIME_DIR")
    if folder and _phases:
        worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
        rows = [[nodeid, phase, seconds, _walls[(nodeid, phase)]] for (nodeid, phase), seconds in _phases.items()]
        (Path(folder) / f"cpu-{worker}.json").write_text(json.dumps({"process_s": _cpu_s(), "phases": rows}))
