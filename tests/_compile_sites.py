"""Opt-in pytest plugin: XLA compiles counted by the line of helmetopt (or of a test) that
asked for them.

``python -m pytest -p tests._compile_sites -n 0 -p no:randomly tests/test_x.py`` prints,
at the end, the 30 source lines whose calls compiled the most XLA seconds, with their
number of compiles. A line that compiles many small programs is an operation run
eagerly, once per shape: a jitted kernel behind the line's host-side checks turns them
into one program per shape (``helmetopt/metrics/kinematics.py`` does so). With
``HELMETOPT_COMPILE_SITES_DIR`` set, every process also writes its figures to
``sites-<worker>.json`` there (for a whole ``-n auto`` run). The durations come from
JAX's public monitoring events (``jax.monitoring``): XLA's compile only, not tracing.
"""

import collections
import inspect
import json
import os
from pathlib import Path

_seconds: collections.Counter = collections.Counter()
_counts: collections.Counter = collections.Counter()
_PACKAGE = f"{os.sep}helmetopt{os.sep}"
_TESTS = f"{os.sep}tests{os.sep}"


def _site() -> str:
    """The innermost helmetopt frame on the stack, else the innermost test frame."""
    frame = inspect.currentframe()
    test = None
    while frame is not None:
        name = frame.f_code.co_filename
        if "site-packages" not in name:
            if _PACKAGE in name:
                return f"helmetopt/{name.split(_PACKAGE, 1)[1]}:{frame.f_lineno} {frame.f_code.co_name}"
            if test is None and _TESTS in name and not name.endswith("_compile_sites.py"):
                test = f"tests/{name.split(_TESTS, 1)[1]}:{frame.f_lineno} {frame.f_code.co_name}"
        frame = frame.f_back
    return test or "(elsewhere)"


def _listen(event: str, duration_s: float, **kwargs) -> None:
    if event == "/jax/core/compile/backend_compile_duration":
        site = _site()
        _seconds[site] += duration_s
        _counts[site] += 1


def pytest_configure(config):
    import jax.monitoring

    jax.monitoring.register_event_duration_secs_listener(_listen)


def pytest_terminal_summary(terminalreporter):
    worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
    folder = os.environ.get("HELMETOPT_COMPILE_SITES_DIR")
    if folder:
        rows = [[site, _counts[site], seconds] for site, seconds in _seconds.most_common()]
        Path(folder, f"sites-{worker}.json").write_text(json.dumps(rows))
    if worker != "main" or not _seconds:
        return
    terminalreporter.write_line("XLA compile seconds by the source line that asked for them:")
    for site, seconds in _seconds.most_common(30):
        terminalreporter.write_line(f"  {seconds:7.2f}s {_counts[site]:5d}x  {site}")
    total = sum(_seconds.values())
    terminalreporter.write_line(f"  {total:7.2f}s {sum(_counts.values()):5d}x  in all")
